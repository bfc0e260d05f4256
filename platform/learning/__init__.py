"""The learning side: LSTM actor-critic, PPO, rollouts, the trainer, checkpoints and run logs."""
