# The Go1 model (envs/go1/go1.xml) and its PD position servos (envs/go1/robot.py: RobotConfig).
# tau = kp (q_des - q) - kd dq at 400 Hz, clipped to the motor limits 23.7 / 23.7 / 35.55 N m.
name: go1
mjcf: null  # null: the packaged envs/go1/go1.xml; or a path to another MJCF with the same names
kp: 150.0  # N m / rad. 150 keeps the nominal stand within 1 cm of its keyframe height (kp 50: 2.4 cm sag)
kd: 2.0  # N m s / rad
joint_damping: 1.0  # N m s / rad, passive, every leg joint
armature: 0.01  # kg m^2, reflected rotor inertia, every leg joint
frictionloss: 0.2  # N m, dry joint friction, every leg joint
floor_friction: 0.8  # nominal sliding friction of the ground (randomization sets it per env)
