# metrics.jsonl plus <run_dir>/metrics.csv; no W&B. The other logger keys (videos) as wandb.yaml sets them.
defaults:
  - wandb
  - _self_
backend: csv
