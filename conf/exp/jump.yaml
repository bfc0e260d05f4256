# @package _global_
# The forward jump only (paper 5.4).
task:
  action_mode: residual
  action_scale: 0.1  # more authority than locomotion's 0.05 for the dynamic skills (README)
trainer:
  skill_weights: {jump: 1.0}
