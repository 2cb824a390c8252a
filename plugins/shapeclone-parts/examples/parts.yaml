# Machine parts (plates, washers, L-brackets with 0-3 through holes) cloned with the embryo that holds
# any closed shape: the shapeclone-parts plugin's source, descriptors, genus check and report section.
#   pip install -e plugins/shapeclone-parts && shapeclone run plugins/shapeclone-parts/examples/parts.yaml
name: machine-parts
seed: 2026
output: shapeclone-results/machine-parts
steps: [extract, clone, compare]

parents:
  name: parts
  count: 80
  seed: 7
  resolution: 45       # a part spans as many grid points as a clone: both meshed by marching cubes alike

descriptors:
  - principal_lengths
  - volume_surface
  - diameters
  - convexity
  - star_shapedness
  - roundness
  - genus
  - shape_diameter

sampler:
  name: gaussian_copula
  bandwidth: 0.2      # a smoothed bootstrap close to the parents' rows: targets whose V/A and thickness fit their lengths
  columns: [c, elongation, flatness, roundness, volume_surface_ratio, equivalent_diameter, convexity, star_shapedness,
            genus, shape_diameter_ratio]

embryo:
  name: sdf_modes
  grid: 40
  variance: 0.999
  conditioning: [genus, elongation, flatness, convexity, star_shapedness, shape_diameter_ratio, roundness]
  bandwidth: 0.15
  jitter: 0.3

polisher:
  name: levelset_smoothing

quality_control:
  - {name: genus}
  - {name: volume_surface, tolerance: 0.05}

clone:
  count: 60
  workers: 1
  attempts_per_target: 20    # a rejected clone is regrown for the same targets
  max_attempts_per_clone: 20
  exhausted_targets: keep_nearest
  levelset_resolution: 45
  levelset_padding: 2

report:
  sections: [parts_topology]   # no grain sections (gradation, thesis tables)
  gallery: 5
