# PPO (TorchRL ClipPPOLoss + GAE), tuned for 2 CPU cores (see platform/learning/README.md).
name: ppo
gamma: 0.99
lmbda: 0.95
clip_epsilon: 0.2
entropy_coeff: 0.0
critic_coeff: 1.0
loss_critic_type: l2
normalize_advantage: true
epochs: 3
minibatches: 4  # over environments: each minibatch holds whole env trajectories
lr: 1.0e-3
lr_schedule: adaptive  # adaptive (KL, rsl_rl) | linear | constant
desired_kl: 0.01
lr_min: 1.0e-5
lr_max: 1.0e-2
max_grad_norm: 1.0
parallel_critic: true  # each gradient step's critic loss + backward on a second thread beside the actor's: the same numbers, both cores (README "Parallel critic")
