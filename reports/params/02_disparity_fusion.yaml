# Full-run parameters of notebooks/02_disparity_fusion.ipynb: smoke False reads HCI cotton
views: all
prior: plane-sweep
