# @package _global_
# The forward jump only (paper 5.4).
task:
  action_mode: residual
  action_scale: 0.25
trainer:
  skill_weights: {jump: 1.0}
