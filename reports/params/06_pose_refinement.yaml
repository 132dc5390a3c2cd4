# Full-run parameters of notebooks/06_pose_refinement.py: frames 0 -> 1 of the shiny box
path: data/synthetic/box_shiny_slide
frame: 0
