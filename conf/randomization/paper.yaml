# The paper's Table 2, plus random pushes on the trunk (magnitudes: our choice, see envs/README.md).
name: paper
mass_std: 0.05  # mass (and inertia) of each body x N(1.00, 0.05)
size_std: 0.05  # size of each geom x N(1.00, 0.05)
friction: [0.4, 1.2]  # ground friction ~ U(0.4, 1.2)
noise:
  joint_pos: 0.002  # rad
  joint_vel: 0.3  # rad/s
  posture: 0.1  # rad (rotation of r_g)
  angular_velocity: 0.3  # rad/s
joint_damping: null  # null: the model's joint damping (robust.yaml randomizes it)
push:
  enabled: true
  force_max: 30.0  # N, horizontal, uniform direction
  torque_max: 5.0  # N m, uniform axis
  duration: [0.05, 0.2]  # s
  interval: [2.0, 6.0]  # s between pushes
