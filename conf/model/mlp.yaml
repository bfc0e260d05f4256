# Comparison policy: an MLP of the LSTM's widths (no memory), MLP critic; every other key as lstm.yaml sets it.
defaults:
  - lstm
  - _self_
name: mlp
critic: mlp
