# Full-run parameters of notebooks/03_sh_initialisation.py: the shiny box, frame 0
path: data/synthetic/box_shiny_slide
frame: 0
