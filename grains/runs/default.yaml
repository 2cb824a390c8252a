# The grain package's default run (`shapeclone run` with no config): clone the grains of the bundled
# real micro-CT scan (snow.tif, from the spam package, GPL-3.0-or-later; see grains/data/snow/README.md).
name: snow-default
seed: 20180501
output: shapeclone-results/snow-default
steps: [extract, clone, compare]

parents:
  name: xrct            # bundled scan when no path is given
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
  - node_radii

sampler:
  name: gaussian_copula
  bandwidth: 0.5      # a smoothed bootstrap of the parents' normal scores: keeps non-linear ties the plain
                      # copula (1) loses (measured on snow and synthetic parents: docs/cloning.md, "Samplers")

embryo:
  name: spherical_mesh
  azimuthal_zones: 28
  polar_zones: 18

polisher:
  name: laplacian
  tolerance: 0.05     # roundness within 0.05 of its target: as accurate as 0.02 on both populations of the
                      # speed-accuracy chart and faster (docs/cloning.md, "The speed-accuracy chart")

quality_control:
  - name: volume_surface
    tolerance: 0.01

clone:
  count: 300
  workers: 2
  levelset_resolution: parents   # the scan's voxel across the parents' median extent (29 points here)
  levelset_padding: 2

report:
  enabled: true
  gallery: 5
