# The reference window in the observation (envs/transforms.py: ReferenceWindow).
horizon: 32  # N: frames t+1 .. t+N
pad_to: 32  # zero-padded to this many frames: observation = 30 + 19 * pad_to = 638 numbers
