# @package _global_
# One policy for every skill (the paper's main result): locomotion states and transitions, kick, jump.
defaults:
  - override /randomization: robust  # Table 2, pushes and the joints' damping: the shipped policy must also walk on other Go1 models
task:
  action_mode: residual
  action_scale: 0.1  # more authority than locomotion's 0.05 for the dynamic skills (README)
  init_start_prob: 0.2  # a fifth of the episodes from frame 0: the skills from their first frame, as evaluated
  termination:
    max_base_drift: {jump: 0.1}  # a jump that lands more than 0.1 m from where its reference lands ends as drift (the bar is 0.40 m of 0.5): runs P, Q and T's jumps dipped in the second hour by landing 0.38-0.41 m, short but standing, which the reward barely sees; applied from trainer.base_drift_from (platform/learning/README.md, runs U and V)
motion:
  jump:
    distance_m: 0.5  # the reference asks 0.05 m more than the paper's 0.45: the policy lands 5-10 % short of its reference (runs K, L: 0.39-0.43 m of 0.45, right at the 0.40 m bar); with 0.5 run N landed 0.44-0.52 m (medians over training; platform/learning/README.md, run N)
trainer:
  skill_weights: {locomotion: 0.45, kick: 0.25, jump: 0.3}  # the base mix; failure sampling moves it to the skill that falls (run N, platform/learning/README.md)
  failure_sampling: 2.0  # each clip's weight x (1 + 2 x its recent fall rate): the kick got 0.40 of the episodes while it was being learned, 0.25-0.27 once it held (run N)
  total_frames: 100000000
  max_minutes: 120
  ema_decay: 0.99  # the policy's weights averaged per iteration; the checkpoints' model_ema (runs E, F: README)
  skills_every: 500  # kick and jump trials from stand every 500 iterations (about 5 minutes; 5-10 s each), as bench skills runs them: skills/kick_success_rate, skills/jump_forward_m_median, ... on the dashboard
  base_drift_from: 0.5  # the jump's drift limit from the second hour on: from the start (run U) half the jump episodes ended by it while the action noise was high, and the kick and the jump were learned later than without it
  swa_start: 0.5  # the second half's uniform average of model_ema, which evaluation loads: run P's last checkpoint kicked 54/100 and jumped 34/100, the average of its second half 93 and 100; run Q with it: kick 95, jump 100 (platform/learning/README.md "Tail average", run Q)
