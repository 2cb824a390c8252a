# The bundled scan's speed-accuracy front (one worker), cheapest first: the chains `calibrate:` tries.
# Written by: nice .venv/bin/python benchmarks/speed_accuracy.py --write-front grains/runs/calibration.yaml
candidates:
- name: polish_tol_0.05
  ms_per_clone: 315.7
  worst_band_ratio: 0.884
  patch:
    polisher:
      tolerance: 0.05
