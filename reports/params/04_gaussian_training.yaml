# Full-run parameters of notebooks/04_gaussian_training.py: the shiny box, frame 0 (also the
# reference-model figure against its mesh)
path: data/synthetic/box_shiny_slide
frame: 0
preset: fast
steps: 200
