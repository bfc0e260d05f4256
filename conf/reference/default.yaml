# The reference window in the observation (the env writes it: envs/batched_env.py, envs/kernels.py).
horizon: 32  # N: frames t+1 .. t+N
pad_to: 32  # zero-padded to this many frames: observation = 30 + 19 * pad_to = 638 numbers
keep_window: false  # true: also emit reference_window (B, pad_to, 19); its numbers are the observation's tail
