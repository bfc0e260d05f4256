# The predictability MLP (paper section 5.5): predicts the next m_out reference frames from the
# n_in given ones; error = RMSE of the standardized predicted window (evals/README.md).
# Width, depth and lr chosen by the search documented in evals/README.md.
n_in: 2
m_out: 30
hidden: 256
depth: 3
lr: 0.001
weight_decay: 0.0
batch_size: 512
max_epochs: 150
patience: 20  # epochs without a better validation loss before stopping early
val_fraction: 0.15
std_floor: 0.02  # floor of each feature's standard deviation in the standardization
max_seconds: 240.0  # safety cap of one fit (the fit is otherwise deterministic: seed, 1 thread)
min_steps_per_epoch: 10
# Windows of a looping state clip weigh this much against a one-shot clip's (transitions, kick,
# jump): the state machine holds each state for seconds between commands (evals/README.md).
loop_weight: 30.0
seed: 0
threads: 1
# The bins of Fig. 8: highly < 0.05, moderately 0.05-0.30, hardly 0.30-0.60; a step at or above
# the last edge is in no bin (reported as "beyond").
edges: [0.0, 0.05, 0.30, 0.60]
bin_names: [highly, moderately, hardly]
