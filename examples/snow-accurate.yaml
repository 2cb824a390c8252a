# The accurate chain on the bundled scan (docs/cloning.md, "Accurate chain"): every sampled
# target set is kept (a rejection regrows the shape for the same targets), each clone's convexity
# is within 1 % of its target and its roundness within 0.005; targets no candidate reaches in 20
# tries keep their nearest miss, and target sets none of whose 200 attempts passed keep their
# nearest attempt. It trades time for accuracy (seconds per clone against the default's tens of ms).
#   shapeclone run examples/snow-accurate.yaml
name: snow-accurate
seed: 20180501
output: shapeclone-results/snow-accurate
steps: [extract, clone, compare]

parents:
  name: xrct                 # no path: the bundled snow.tif
  voxel_size: 1.0
  length_unit: voxel

descriptors:
  - principal_lengths
  - equivalent_ellipsoid
  - volume_surface
  - diameters
  - convexity
  - star_shapedness
  - roundness
  - {name: node_radii, azimuthal_zones: 40, polar_zones: 26}   # the embryo's mesh, below

sampler:
  name: gaussian_copula
  bandwidth: 0.5
  columns: [c, elongation, flatness, roundness, volume_surface_ratio, equivalent_diameter, convexity]

embryo:
  name: spherical_mesh
  azimuthal_zones: 40        # finer than the thesis's 28 x 18: the mesh rounds elongated grains less
  polar_zones: 26

polisher:
  name: laplacian
  tolerance: 0.005           # roundness within 0.005 of its target (default 0.02)
  max_evaluations: 10
  sharpen_above: 0           # look for a sharper sibling whenever the raw clone is rounder than its target
  sharper_siblings: 8

quality_control:
  - {name: volume_surface, tolerance: 0.01}
  - {name: descriptor, descriptor: convexity, tolerance: 0.01}

clone:
  count: 100
  workers: 2
  attempts_per_target: 200   # regrow for the same targets
  max_attempts_per_clone: 2000
  require_polish_target: true
  unreached_patience: 20     # after 20 misses keep the nearest that passed every check
  exhausted_targets: keep_nearest   # after 200 rejections keep the nearest attempt, never drop the target set
  levelset_resolution: 45
  levelset_padding: 2

report:
  enabled: true
  gallery: 5
