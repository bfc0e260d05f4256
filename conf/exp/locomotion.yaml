# @package _global_
# Locomotion only: the nine states and their transitions (paper 5.2).
task:
  action_mode: residual  # q_des = qj_hat[t+1] + action_scale * a (measured: see platform/learning/README.md)
  action_scale: 0.05  # rad per unit: measured best of 0.25 / 0.1 / 0.05 for locomotion (README)
trainer:
  skill_weights: {locomotion: 1.0}
