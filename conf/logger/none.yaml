# Only <run_dir>/metrics.jsonl (always written). The other logger keys (videos) as wandb.yaml sets them.
defaults:
  - wandb
  - _self_
backend: none
