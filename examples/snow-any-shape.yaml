# The bundled scan cloned by the embryo that holds any closed shape (docs/cloning.md, "sdf_modes"):
# a shape model of the parents' signed-distance fields, 16 candidate fields per clone (the one
# nearest the V/A and diameter targets is grown), polished by smoothing its level set with the
# V/A held by a detail gain. A rejected clone is regrown for the same targets up to 8 times, then
# its nearest attempt is kept, so hard target sets (small, round grains) are not lost.
#   shapeclone run examples/snow-any-shape.yaml
name: snow-any-shape
seed: 20180501
output: shapeclone-results/snow-any-shape
steps: [extract, clone, compare]

parents:
  name: xrct                 # no path: the bundled snow.tif
  voxel_size: 1.0
  length_unit: voxel

descriptors: [principal_lengths, equivalent_ellipsoid, volume_surface, diameters, convexity, star_shapedness, roundness]

sampler:
  name: gaussian_copula
  bandwidth: 0.5

embryo:
  name: sdf_modes
  grid: 32                   # canonical grid points per axis
  candidates: 16             # fields drawn per clone

polisher:
  name: levelset_smoothing
  tolerance: 0.005
  sharper_siblings: 4        # candidates tried when the grown one is rounder than its target
  match_volume_surface: true

quality_control:
  - {name: volume_surface, tolerance: 0.01}

clone:
  count: 300
  workers: 2
  attempts_per_target: 8     # regrow for the same targets
  exhausted_targets: keep_nearest
  levelset_resolution: 45
  levelset_padding: 2

report:
  enabled: true
  gallery: 5
