# @package _global_
# One policy for every skill, 2 hours on 2 cores with the robust randomization: the shipped policy's recipe
# (policies/go1_multi_skill). exp/multi_skill reaches the targets in 30 minutes under randomization paper; this one
# trains a policy that also walks on other Go1 models (python -m platform.bench sim2sim).
defaults:
  - override /randomization: robust  # Table 2, pushes and the joints' damping: the shipped policy must also walk on other Go1 models
task:
  action_mode: residual
  action_scale: 0.1  # rad per unit action: more authority than locomotion's 0.05 for the dynamic skills (not measured)
  init_start_prob: 0.2  # a fifth of the episodes from frame 0: the skills from their first frame, as evaluated
  termination:
    max_base_drift: {jump: 0.1}  # m: a jump that lands more than 0.1 m from where its reference lands ends as drift (the bar is 0.40 m of 0.5): without it the jump dips in the second hour to landings of 0.38-0.41 m, short but standing, which the reward barely sees (measured: a 2-hour seed-1 run ends at jump 34/100 without it, 100/100 with it; python -m platform.bench skills --run RUN --trials 100); applied from trainer.base_drift_from
motion:
  jump:
    distance_m: 0.5  # m: 0.05 m more than the paper's 0.45, because the policy lands 5-10 % short of its reference (0.39-0.43 m of 0.45, right at the 0.40 m bar; with 0.5 it lands 0.44-0.52 m, medians over training)
trainer:
  skill_weights: {locomotion: 0.45, kick: 0.25, jump: 0.3}  # the base mix; failure sampling moves it towards the skill that falls
  failure_sampling: 2.0  # each clip's weight x (1 + 2 x its recent fall rate): the kick gets about 0.40 of the episodes while it is being learned, 0.25-0.27 once it holds
  total_frames: 100000000
  max_minutes: 120
  ema_decay: 0.99  # the policy's weights averaged per iteration (the checkpoints' model_ema), the input of swa_start's average
  skills_every: 500  # kick and jump trials from stand every 500 iterations (about 5 minutes; 5-10 s each), as bench skills runs them: skills/kick_success_rate, skills/jump_forward_m_median, ... on the dashboard
  base_drift_from: 0.5  # training progress from which the jump's drift limit applies: from the start it ends half the jump episodes while the action noise is high, and the kick and the jump are learned later
  swa_start: 0.5  # training progress from which the uniform average of model_ema is kept (what evaluation loads): the skills come and go between checkpoints in the second hour (a last checkpoint at kick 54 / jump 34 of 100 had a second-half average at 93 / 100: python -m platform.evaluate average RUN --from N)
