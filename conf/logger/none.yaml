# Only <run_dir>/metrics.jsonl (always written).
backend: none
