# @package _global_
# The high kick only (paper 5.3).
task:
  action_mode: residual
  action_scale: 0.1  # more authority than locomotion's 0.05 for the dynamic skills (README)
trainer:
  skill_weights: {kick: 1.0}
