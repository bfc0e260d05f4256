"""The robot state's layout: the first 30 numbers of the policy's observation (keys.ROBOT_STATE).

One definition, read by the task that writes it (envs/tasks/imitation.py), the metrics that read it
(evals/tracking.py) and the exporter that records it in a policy's policy.json (platform/export.py),
from which the controller runtime builds its observation. Python only: no dependency.
"""

ROBOT_STATE_DIM = 30
#: slices into the 30 numbers
Q_J = slice(0, 12)  # joint positions (rad), joint order FR FL RR RL x hip thigh calf
DQ_J = slice(12, 24)  # joint velocities (rad/s)
OMEGA = slice(24, 27)  # trunk angular velocity, trunk frame (rad/s)
R_G = slice(27, 30)  # unit gravity direction in the trunk frame
#: name -> slice, in order (the exported policy's observation layout)
ROBOT_STATE_LAYOUT: dict[str, slice] = {"q_j": Q_J, "dq_j": DQ_J, "omega": OMEGA, "r_g": R_G}
