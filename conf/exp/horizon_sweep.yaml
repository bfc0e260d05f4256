# @package _global_
# `python -m platform.train -m +exp=horizon_sweep`: one locomotion policy per reference horizon,
# two jobs at a time with Hydra's joblib launcher, one MuJoCo thread and one torch thread each.
defaults:
  - override /hydra/launcher: joblib_local  # the plugin joblib, 2 jobs (conf/hydra/launcher/joblib_local.yaml)

task:
  action_mode: residual
  action_scale: 0.05  # rad per unit action: the best of 0.25 / 0.1 / 0.05 for locomotion (platform/learning/README.md, Decisions)
env:
  num_envs: 128
  threads: 1
trainer:
  skill_weights: {locomotion: 1.0}
  torch_threads: 1
  max_minutes: 20

hydra:
  sweeper:
    params:
      reference.horizon: 1,2,4,8,16,32
