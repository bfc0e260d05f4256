# @package _global_
# One policy for every skill (the paper's main result): locomotion states and transitions, kick, jump, in 30
# minutes on 2 cores. The 2-hour recipe with the robust randomization, for a policy that must also walk on other
# Go1 models (the shipped policy, sim-to-sim), is exp/multi_skill_robust.
task:
  action_mode: residual
  action_scale: 0.05  # rad per unit action: locomotion velocity 0.169 m/s at 0.05 against 0.214 at 0.1 (28.8 M frames, randomization paper); the kick and the jump hold 100/100 at both
  init_start_prob: 0.2  # a fifth of the episodes from frame 0: the skills from their first frame, as evaluated
  termination:
    max_base_drift: {jump: 0.1}  # m: a jump that lands more than 0.1 m from where its reference lands ends as drift (the reward barely sees a short landing); applied from trainer.base_drift_from
motion:
  jump:
    distance_m: 0.5  # m: 0.05 m more than the paper's 0.45, because the policy lands 5-10 % short of its reference
model:
  critic: mlp  # the locomotion preset's privileged MLP critic (exp/locomotion): the rollout's actor + critic step 6.4 -> 3.6 ms
  privileged_critic: true
algo:
  epochs: 1  # one pass in 2 minibatches: bench train --exp multi_skill 0.366 -> 0.629 with the critic above
  minibatches: 2
trainer:
  skill_weights: {locomotion: 0.7, kick: 0.15, jump: 0.15}  # the kick and the jump hold 100/100 from 3 M frames on; locomotion's velocity tracking needs the frames
  failure_sampling: 2.0  # each clip's weight x (1 + 2 x its recent fall rate): a skill that starts to fall gets more episodes
  total_frames: 100000000
  max_minutes: 30
  ema_decay: 0.99  # the policy's weights averaged per iteration (the checkpoints' model_ema), the input of swa_start's average
  skills_every: 500  # kick and jump trials from stand every 500 iterations, as bench skills runs them: skills/kick_success_rate, ... on the dashboard
  base_drift_from: 0.5  # training progress from which the jump's drift limit applies: from the start it ends half the jump episodes while the action noise is high
  swa_start: 0.5  # training progress from which the uniform average of model_ema is kept (what evaluation loads)
