"""Simulation: the Go1 MJCF asset, batched physics, tasks, the TorchRL env and its transforms."""
