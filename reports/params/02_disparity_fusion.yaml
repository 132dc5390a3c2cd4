# Full-run parameters of notebooks/02_disparity_fusion.py: smoke False reads HCI cotton
views: all
prior: plane-sweep
