# @package _global_
# Locomotion only: the nine states and their transitions (paper 5.2).
task:
  action_mode: residual  # q_des = qj_hat[t+1] + action_scale * a: tracks joints and velocity better than absolute from the first iterations
  action_scale: 0.05  # rad per unit action: the best of 0.25 / 0.1 / 0.05 for locomotion (eval velocity 0.353 / 0.185 / 0.172 m/s at equal frames): the std of 1.0 is in action units
model:
  # the policy stays the paper's 2 x 64 LSTM; its critic is a memoryless 2 x 64 MLP that also reads the true
  # trunk velocity and the friction (legged_gym's asymmetric critic): the rollout's actor + critic step
  # 6.4 -> 3.6 ms, the 2 x 2 update 0.45 -> 0.33 CPU s, on a host without AVX-512
  critic: mlp
  privileged_critic: true
algo:
  # one pass over the batch in 2 minibatches of 128 envs (multi_skill's 3 x 4 makes three). With the
  # critic above, 30 minutes meet every target (falls 0.00, 0.101 m/s, 0.064 rad; seed 1: 0.00 / 0.118 /
  # 0.077) and bench train goes 0.49-0.52 -> 0.60-0.69 on a host without AVX-512 (measured:
  # python -m platform.bench learn --exp locomotion --minutes 30; python -m platform.bench train)
  epochs: 1
  minibatches: 2
trainer:
  skill_weights: {locomotion: 1.0}
