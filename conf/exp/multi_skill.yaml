# @package _global_
# One policy for every skill (the paper's main result): locomotion states and transitions, kick, jump.
task:
  action_mode: residual
  action_scale: 0.1  # more authority than locomotion's 0.05 for the dynamic skills (README)
trainer:
  skill_weights: {locomotion: 0.5, kick: 0.3, jump: 0.2}  # kick 0.2 -> 0.3: the kick learned from stand in 2 h (platform/learning/README.md)
  total_frames: 100000000
  max_minutes: 120
