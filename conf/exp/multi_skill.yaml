# @package _global_
# One policy for every skill (the paper's main result): locomotion states and transitions, kick, jump.
task:
  action_mode: residual
  action_scale: 0.1  # more authority than locomotion's 0.05 for the dynamic skills (README)
  init_start_prob: 0.2  # a fifth of the episodes from frame 0: the skills from their first frame, as evaluated
trainer:
  skill_weights: {locomotion: 0.45, kick: 0.3, jump: 0.25}  # kick 0.2 -> 0.3: the kick learned from stand in 2 h; jump 0.2 -> 0.25 (run H) (platform/learning/README.md)
  total_frames: 100000000
  max_minutes: 120
  ema_decay: 0.99  # the policy's weights averaged per iteration; the checkpoints' model_ema (runs E, F: README)
