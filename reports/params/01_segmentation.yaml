# Full-run parameters of notebooks/01_segmentation.py (smoke runs override smoke/out_dir)
path: data/synthetic/jug_glossy_tilt
n_frames: 3
