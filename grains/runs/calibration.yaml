# The bundled scan's speed-accuracy front (one worker), cheapest first: the chains `calibrate:` tries.
# Written by: nice .venv/bin/python benchmarks/speed_accuracy.py --write-front grains/runs/calibration.yaml
candidates:
- name: mesh_20x12
  ms_per_clone: 1048.1
  worst_band_ratio: 2.783
  patch:
    embryo:
      azimuthal_zones: 20
      polar_zones: 12
    descriptors:
      node_radii:
        azimuthal_zones: 20
        polar_zones: 12
- name: levelset_32
  ms_per_clone: 1124.6
  worst_band_ratio: 1.112
  patch:
    clone:
      levelset_resolution: 32
- name: accurate
  ms_per_clone: 51484.1
  worst_band_ratio: 0.993
  patch:
    embryo:
      azimuthal_zones: 40
      polar_zones: 26
    descriptors:
      node_radii:
        azimuthal_zones: 40
        polar_zones: 26
    sampler:
      bandwidth: 0.5
      columns:
      - c
      - elongation
      - flatness
      - roundness
      - volume_surface_ratio
      - equivalent_diameter
      - convexity
    polisher:
      tolerance: 0.005
      max_evaluations: 10
      sharper_siblings: 8
      sharpen_above: 0
    quality_control:
    - name: volume_surface
      tolerance: 0.01
    - name: descriptor
      descriptor: convexity
      tolerance: 0.01
    clone:
      attempts_per_target: 200
      max_attempts_per_clone: 2000
      require_polish_target: true
      unreached_patience: 20
      exhausted_targets: keep_nearest
