"""The controller runtime: a trained policy outside the training stack (numpy, mujoco, onnxruntime only).

``spec`` reads and checks an exported policy's ``policy.json``; ``policy`` runs its ONNX graph with the
LSTM state; ``controller`` runs the animation state machine online, builds the observation in the
training layout and applies the PD law through a ``robot`` backend (MuJoCo here). Nothing in this
package imports torch, torchrl, tensordict, hydra or omegaconf (tests/test_deploy.py checks it).
"""
