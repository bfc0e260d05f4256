# The predictability MLP (paper section 5.5): predicts the next m_out reference frames from the
# n_in given ones; error = RMSE of the standardized predicted window (evals/README.md).
# Width, depth and lr chosen by the search documented in evals/README.md.
n_in: 2
m_out: 30
hidden: 512
depth: 3
lr: 0.001
weight_decay: 0.0
batch_size: 256
max_epochs: 400
patience: 25
val_fraction: 0.15
std_floor: 0.02
max_seconds: 90.0
min_steps_per_epoch: 50
seed: 0
threads: 2
# The bins of Fig. 8: highly < 0.05, moderately 0.05-0.30, hardly 0.30-0.60; a step at or above
# the last edge is in no bin (reported as "beyond").
edges: [0.0, 0.05, 0.30, 0.60]
bin_names: [highly, moderately, hardly]
