# The thesis's chain (GSC 2.0) on the bundled scan's grains: histogram sampler, conditional V/A check, one radial
# radius field per attempt.
name: snow-thesis
seed: 2018
output: shapeclone-results/bench-snow-thesis
steps: [extract, clone]
parents: {name: xrct}
descriptors:
  - principal_lengths
  - volume_surface
  - diameters
  - roundness
  - convexity
  - {name: node_radii, azimuthal_zones: 28, polar_zones: 18}
sampler: {name: gsc_histogram, columns: [aspect_ratio, c, roundness, volume_surface_ratio]}
embryo: {name: spherical_mesh, azimuthal_zones: 28, polar_zones: 18, radii_mode: thesis, candidates: 1, radius_frame: radial}
polisher: {name: laplacian, match_volume_surface: false}
quality_control:
  - {name: volume_surface, tolerance: 0.01, mode: conditional}
clone: {count: 300, workers: 1, max_attempts_per_clone: 1000, levelset_resolution: 45, levelset_padding: 2}
report: {gallery: 0}
