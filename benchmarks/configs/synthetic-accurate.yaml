# The accurate chain (docs/cloning.md, "Accurate chain"; its record: --set clone.count=200): a 40 x (26 + 2)
# embryo, 32 sharper polish siblings, a convexity check on each clone's own target, 200 attempts per target set with
# patience 60 and the nearest attempt kept (docs/cloning.md, "Target-set policies").
# 10 000 in ranges: shapeclone run benchmarks/configs/synthetic-accurate.yaml --set clone.count=1000 --first-clone K --set output=rK,
# then shapeclone merge r0 r1000 ... -o all and benchmarks/clone_accuracy.py --from-run synthetic=all
name: synthetic-accurate
seed: 2018
output: shapeclone-results/bench-synthetic-accurate
steps: [extract, clone]
parents: {name: synthetic_harmonics, count: 2000, seed: 2018}
descriptors:
  - principal_lengths
  - volume_surface
  - diameters
  - roundness
  - convexity
  - {name: node_radii, azimuthal_zones: 40, polar_zones: 26}   # on the embryo's mesh
sampler:
  name: gaussian_copula
  bandwidth: 0.3
  columns: [c, elongation, flatness, roundness, volume_surface_ratio, equivalent_diameter, convexity]
embryo: {name: spherical_mesh, azimuthal_zones: 40, polar_zones: 26}
polisher: {name: laplacian, tolerance: 0.005, max_evaluations: 10, sharper_siblings: 32, sharpen_above: 0}
quality_control:
  - {name: volume_surface, tolerance: 0.01, mode: target}
  - {name: descriptor, descriptor: convexity, tolerance: 0.001}
clone:
  count: 10000
  workers: 2
  max_attempts_per_clone: 2000
  attempts_per_target: 200
  require_polish_target: true
  unreached_patience: 60
  exhausted_targets: keep_nearest
  levelset_resolution: 45
  levelset_padding: 2
report: {gallery: 0}
