# Full-run parameters of notebooks/06_pose_refinement.ipynb: frames 0 -> 1 of the shiny box
path: data/synthetic/box_shiny_slide
frame: 0
