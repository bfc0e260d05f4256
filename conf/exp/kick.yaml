# @package _global_
# The high kick only (paper 5.3).
task:
  action_mode: residual
  action_scale: 0.1  # rad per unit action: more authority than locomotion's 0.05 for the dynamic skills (not measured)
trainer:
  skill_weights: {kick: 1.0}
