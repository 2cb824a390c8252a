# Clone the bundled real micro-CT scan with the thesis's settings and a larger run than the
# embedded default:  shapeclone run examples/snow.yaml
name: snow-thesis-settings
seed: 7
output: shapeclone-results/snow-thesis-settings
steps: [extract, clone, compare]

parents:
  name: xrct                 # no path: the bundled snow.tif
  voxel_size: 1.0
  length_unit: voxel
  smoothing_sigma: 1.0       # Gaussian smoothing before Otsu [voxels]
  threshold: otsu
  min_voxels: 100

descriptors: [principal_lengths, equivalent_ellipsoid, volume_surface, diameters, convexity, star_shapedness, roundness, node_radii]

sampler:
  name: gaussian_copula      # or gsc_histogram for the thesis's pairwise histogram PDFs

embryo:
  name: spherical_mesh
  azimuthal_zones: 28        # thesis: 28 x (18 + 2)
  polar_zones: 18

polisher:
  name: laplacian

quality_control:
  - name: volume_surface
    tolerance: 0.01          # thesis: 1 %
  - name: diameter           # the thesis's proposed fix for its diameter bias
    tolerance: 0.02

clone:
  count: 500
  workers: 2
  levelset_resolution: 45    # thesis: 45^3
  levelset_padding: 2
