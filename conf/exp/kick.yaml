# @package _global_
# The high kick only (paper 5.3).
task:
  action_mode: residual
  action_scale: 0.25
trainer:
  skill_weights: {kick: 1.0}
