# The default chain on synthetic spherical-harmonic parents (not grown by the embryo: a non-circular test).
# nice .venv/bin/python benchmarks/clone_accuracy.py benchmarks/configs/synthetic-default.yaml --set clone.count=2000
name: synthetic-default
seed: 2018
output: shapeclone-results/bench-synthetic-default
steps: [extract, clone]
parents: {name: synthetic_harmonics, count: 2000, seed: 2018}
descriptors:
  - principal_lengths
  - volume_surface
  - diameters
  - roundness
  - convexity
  - {name: node_radii, azimuthal_zones: 28, polar_zones: 18}   # on the embryo's mesh
sampler: {name: gaussian_copula, bandwidth: 0.5}
embryo: {name: spherical_mesh, azimuthal_zones: 28, polar_zones: 18}
polisher: {name: laplacian, tolerance: 0.05}
quality_control:
  - {name: volume_surface, tolerance: 0.01, mode: target}
clone:
  count: 10000
  workers: 1
  max_attempts_per_clone: 1000
  levelset_resolution: parents
  levelset_padding: 2
report: {gallery: 0}
