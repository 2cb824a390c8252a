# The bundled scan's strict speed-accuracy front (one worker), cheapest first: the chains `calibrate:` tries.
# Written by: nice .venv/bin/python benchmarks/speed_accuracy.py --write-front grains/runs/calibration.yaml
candidates:
- name: mesh_40x26
  ms_per_clone: 33.4
  worst_band_ratio: 1.83
  patch:
    embryo:
      azimuthal_zones: 40
      polar_zones: 26
    descriptors:
      node_radii:
        azimuthal_zones: 40
        polar_zones: 26
- name: default
  ms_per_clone: 35.8
  worst_band_ratio: 1.828
  patch: {}
- name: qc_0.03
  ms_per_clone: 42.7
  worst_band_ratio: 1.826
  patch:
    quality_control:
    - name: volume_surface
      tolerance: 0.03
- name: sdf_modes
  ms_per_clone: 1061.8
  worst_band_ratio: 1.005
  patch:
    embryo:
      name: sdf_modes
    polisher:
      name: levelset_smoothing
    clone:
      attempts_per_target: 8
      exhausted_targets: keep_nearest
      levelset_resolution: 45
- name: accurate
  ms_per_clone: 5164.4
  worst_band_ratio: 0.888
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
      levelset_resolution: 45
