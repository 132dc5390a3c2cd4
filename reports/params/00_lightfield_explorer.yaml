# Full-run parameters of notebooks/00_lightfield_explorer.py (smoke runs override smoke/out_dir)
path: ../shared/data/real/hci_4d_lf_benchmark/cotton
