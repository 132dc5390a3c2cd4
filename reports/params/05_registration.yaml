# Full-run parameters of notebooks/05_registration.py: frames 1 -> 2 of the shiny box
path: data/synthetic/box_shiny_slide
frame: 1
