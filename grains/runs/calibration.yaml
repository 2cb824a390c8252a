# The bundled scan's speed-accuracy front (one worker), cheapest first: the chains `calibrate:` tries.
# Written by: nice .venv/bin/python benchmarks/speed_accuracy.py --write-front grains/runs/calibration.yaml
candidates:
- name: levelset_32
  ms_per_clone: 88.9
  worst_band_ratio: 1.83
  patch:
    clone:
      levelset_resolution: 32
- name: mesh_40x26
  ms_per_clone: 151.5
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
  ms_per_clone: 373.2
  worst_band_ratio: 1.728
  patch:
    polisher:
      sharper_siblings: 16
      sharpen_above: 0
- name: sdf_modes
  ms_per_clone: 1584.4
  worst_band_ratio: 1.036
  patch:
    embryo:
      name: sdf_modes
    polisher:
      name: levelset_smoothing
    clone:
      attempts_per_target: 8
      exhausted_targets: keep_nearest
