# The imitation task (envs/tasks/imitation.py; schema envs/config.py: TaskConfig). Paper section 3.5.
name: imitation
init: random  # random: reference state initialization at a random frame; start: frame 0 (evaluation)
init_start_prob: 0.0  # with init=random: this share of the episodes starts at frame 0 (a skill from its first frame)
action_mode: absolute  # absolute: q_des = nominal pose + action_scale * a; residual: q_des = qj_hat[t+1] + action_scale * a
action_scale: 0.5  # rad per unit action
episode_seconds: 10.0  # time limit (truncated, not terminated)
reward:
  weights: {r_v: 0.2, r_h: 0.1, r_b: 0.1, r_tau: 0.2, r_j: 0.4}  # eq. (1)
  velocity_scale: 8.0  # eq. (2) exp(-8 ||v - v_hat||^2)
  height_scale: 80.0  # eq. (3)
  posture_scale: 80.0  # eq. (4)
  torque_coef: 0.05  # eq. (5) exp(-||0.05 tau||^2), tau in N m
  torque_rate_coef: 0.5  # eq. (5) exp(-||0.5 dtau||^2), dtau in N m per policy step (0.01 s)
  torque_mix: 0.5  # eq. (5) 0.5 / 0.5
  joint_pos_scale: 2.0  # eq. (6)
  joint_vel_scale: 2.0  # eq. (6)
  joint_pos_weight: 0.25  # eq. (6) as printed: 0.25 on positions ...
  joint_vel_weight: 0.75  # ... 0.75 on velocities (see envs/README.md)
termination:
  min_height: 0.12  # m: trunk lower is a fall
  max_tilt: 1.2  # rad: trunk z axis further from world z is a fall
  trunk_contact: true  # trunk touching the ground is a fall
  max_height_error: 0.15  # m: |h - h_hat| beyond is drift
  max_posture_error: 0.8  # ||r_g - rg_hat|| beyond is drift (about 47 degrees)
  max_joint_error: 1.0  # rad: RMS joint error beyond is drift
  max_base_drift: null  # m per skill, e.g. {jump: 0.1}: the trunk's horizontal distance from the reference's beyond is drift (non-looping clips; evaluation switches it off)
