# Full-run parameters of notebooks/08_paper_figures.py: reads reports/bench (lift bench output)
bench_dir: reports/bench
suite_dir: data/synthetic
qualitative_sequence: box_shiny_slide
