# The paper's Table 2 and the pushes (paper.yaml), and each leg joint's viscous damping: the Go1's published
# models disagree on it (envs/go1/go1.xml: 1 N m s/rad; MuJoCo Menagerie's: 2 on thigh and calf, 1 on the
# abduction), and a policy trained at one value tracks velocity worse on the other (python -m platform.bench
# sim2sim). Evaluation keeps `paper`: this preset is for training.
defaults:
  - paper
  - _self_
name: robust
joint_damping: [0.5, 2.5]  # each joint's damping x U(0.5, 2.5) per episode: 0.5-2.5 N m s/rad on this MJCF
