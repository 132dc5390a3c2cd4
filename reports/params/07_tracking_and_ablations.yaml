# Full-run parameters of notebooks/07_tracking_and_ablations.py: reuses the lift bench runs
sequence: data/synthetic/jug_glossy_tilt
runs_dir: reports/bench/runs/sensor
