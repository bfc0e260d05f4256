# No domain randomization: nominal masses, sizes and friction, no observation noise, no pushes.
name: none
mass_std: 0.0
size_std: 0.0
friction: null  # null: the robot config's floor_friction
noise: {joint_pos: 0.0, joint_vel: 0.0, posture: 0.0, angular_velocity: 0.0}
push: {enabled: false, force_max: 0.0, torque_max: 0.0, duration: [0.05, 0.2], interval: [2.0, 6.0]}
joint_damping: null  # null: the model's joint damping
