# Comparison policy: an MLP of the same widths (no memory), MLP critic.
name: mlp
hidden_size: 64
num_layers: 2
critic: mlp
privileged_critic: false
std_init: 1.0
std_final: 0.1
std_schedule: exponential
normalize_observations: true
recurrent_backend: segments
