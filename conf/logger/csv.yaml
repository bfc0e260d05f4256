# metrics.jsonl plus <run_dir>/metrics.csv; no W&B.
backend: csv
