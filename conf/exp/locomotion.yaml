# @package _global_
# Locomotion only: the nine states and their transitions (paper 5.2).
task:
  action_mode: residual  # q_des = qj_hat[t+1] + action_scale * a (measured: see platform/learning/README.md)
  action_scale: 0.05  # rad per unit: measured best of 0.25 / 0.1 / 0.05 for locomotion (README)
algo:
  epochs: 2  # 2 x 2 gradient steps of 128 envs per iteration, two thirds of the 3 x 4 update's FLOPs: 30 minutes met every target with more margin (falls 0.00, 0.093 m/s, 0.057 rad: run loco30_X) and bench train went 0.48 -> 0.58 (median of six; platform/learning/README.md)
  minibatches: 2
trainer:
  skill_weights: {locomotion: 1.0}
