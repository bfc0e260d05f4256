# @package _global_
# Locomotion only: the nine states and their transitions (paper 5.2).
task:
  action_mode: residual  # q_des = qj_hat[t+1] + action_scale * a (measured: see platform/learning/README.md)
  action_scale: 0.05  # rad per unit: measured best of 0.25 / 0.1 / 0.05 for locomotion (README)
model:
  # the policy stays the paper's 2 x 64 LSTM; its critic is a memoryless 2 x 64 MLP that also reads the true
  # trunk velocity and the friction (legged_gym's asymmetric critic): half the per-step critic cost
  critic: mlp
  privileged_critic: true
algo:
  # one pass over the batch in 2 minibatches of 128 envs (a quarter of multi_skill's 3 x 4 update). With the
  # critic above, 30 minutes met every target (run loco30_mlpp_e1: falls 0.00, 0.101 m/s, 0.064 rad, as the
  # 2 x 2 LSTM-critic run loco30_X's 0.00 / 0.093 / 0.057) and bench train went 0.50-0.53 -> 0.6+ on a host
  # without bf16 (platform/learning/README.md, "A lighter update for locomotion")
  epochs: 1
  minibatches: 2
trainer:
  skill_weights: {locomotion: 1.0}
