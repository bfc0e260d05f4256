# @package _global_
# The forward jump only (paper 5.4).
task:
  action_mode: residual
  action_scale: 0.1  # rad per unit action: more authority than locomotion's 0.05 for the dynamic skills (not measured)
trainer:
  skill_weights: {jump: 1.0}
