# Full-run parameters of notebooks/09_keyframes_and_drift.py (the revisit and long suite sequences)
sequences: [data/synthetic/box_diffuse_revisit, data/synthetic/teabox_diffuse_long]
runs_dir: reports/bench/drift  # where make bench writes them (benchmarks/bench_lift_suite.sh)
