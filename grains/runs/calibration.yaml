# The bundled scan's speed-accuracy front (one worker), cheapest first: the chains `calibrate:` tries.
# Written by: nice .venv/bin/python benchmarks/speed_accuracy.py --write-front grains/runs/calibration.yaml
candidates:
- name: levelset_32
  ms_per_clone: 69.9
  worst_band_ratio: 1.83
  patch:
    clone:
      levelset_resolution: 32
- name: mesh_40x26
  ms_per_clone: 116.5
  worst_band_ratio: 1.744
  patch:
    embryo:
      azimuthal_zones: 40
      polar_zones: 26
    descriptors:
      node_radii:
        azimuthal_zones: 40
        polar_zones: 26
- name: siblings_16
  ms_per_clone: 326.3
  worst_band_ratio: 1.728
  patch:
    polisher:
      sharper_siblings: 16
      sharpen_above: 0
- name: sdf_modes
  ms_per_clone: 3302.2
  worst_band_ratio: 1.485
  patch:
    embryo:
      name: sdf_modes
    polisher:
      name: levelset_smoothing
- name: accurate
  ms_per_clone: 8038.5
  worst_band_ratio: 1.067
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
