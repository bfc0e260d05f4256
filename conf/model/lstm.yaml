# The paper's policy (section 5.1): LSTM, two layers of 64 units; value network of the same shape.
name: lstm
hidden_size: 64
num_layers: 2
critic: lstm  # lstm | mlp
privileged_critic: false  # true: the critic also reads keys.PRIVILEGED (trunk velocity, friction, ...)
# action std: trainable, starts at std_init, clamped to a ceiling that falls to std_final at the end
std_init: 1.0
std_final: 0.1
std_schedule: exponential  # exponential | linear
normalize_observations: true
recurrent_backend: segments  # segments (one unpacked nn.LSTM call, platform/learning/segments.py) | pad | scan (TorchRL)
precision: bf16  # bf16 | fp32: the training-mode LSTM under CPU bf16 autocast where the CPU has it (platform/learning/README.md)
encoder: 64  # > 0: a linear input projection (D -> encoder) before each LSTM: a rank-limited input matrix; 0: the paper's plain LSTM (README "Input projection")
