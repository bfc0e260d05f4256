# The imitation task (envs/tasks/imitation.py; schema envs/config.py: TaskConfig). Paper section 3.5.
name: imitation
init: random  # random: reference state initialization at a random frame; start: frame 0 (evaluation)
init_start_prob: 0.0  # with init=random: this share of the episodes starts at frame 0 (a skill from its first frame)
action_mode: absolute  # absolute: q_des = nominal pose + action_scale * a; residual: q_des = qj_hat[t+1] + action_scale * a
action_scale: 0.5  # rad per unit action
episode_seconds: 10.0  # time limit (truncated, not terminated)
reward:  # eq. (1): r = sum of weight x term; each term's formula and parameters: envs/rewards.py
  r_v: {weight: 0.2, scale: 8.0}  # eq. (2): exp(-8 ||v - v_hat||^2)
  r_h: {weight: 0.1, scale: 80.0}  # eq. (3): exp(-80 (h - h_hat)^2)
  r_b: {weight: 0.1, scale: 80.0}  # eq. (4): exp(-80 ||r_g - rg_hat||^2)
  # eq. (5): 0.5 exp(-||0.05 tau||^2) + 0.5 exp(-||0.5 dtau||^2), tau in N m, dtau in N m per policy step (0.01 s)
  r_tau: {weight: 0.2, torque_coef: 0.05, rate_coef: 0.5, mix: 0.5}
  # eq. (6) as printed: 0.25 exp(-2 ||q_j - qj_hat||^2) on positions + 0.75 exp(-2 ||dq_j - dqj_hat||^2) on
  # velocities (see envs/README.md)
  r_j: {weight: 0.4, pos_scale: 2.0, vel_scale: 2.0, pos_weight: 0.25, vel_weight: 0.75}
termination:
  min_height: 0.12  # m: trunk lower is a fall
  max_tilt: 1.2  # rad: trunk z axis further from world z is a fall
  trunk_contact: true  # trunk touching the ground is a fall
  max_height_error: 0.15  # m: |h - h_hat| beyond is drift
  max_posture_error: 0.8  # ||r_g - rg_hat|| beyond is drift (about 47 degrees)
  max_joint_error: 1.0  # rad: RMS joint error beyond is drift
  max_base_drift: null  # m per skill, e.g. {jump: 0.1}: the trunk's horizontal distance from the reference's beyond is drift (non-looping clips; evaluation switches it off)
