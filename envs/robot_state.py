"""The robot state's fields as slices (its layout is platform/layouts.py ROBOT_STATE; the trunk measures
that fill it are platform/motion/rotations.py's batched helpers).

Read by the task that writes it (envs/tasks/imitation.py), the metrics that read it (evals/tracking.py)
and ``python -m platform.play``, which measures a controller run.
"""

from platform.layouts import ROBOT_STATE

ROBOT_STATE_DIM = ROBOT_STATE.dim
#: slices into the robot state (platform/layouts.py ROBOT_STATE)
Q_J, DQ_J, OMEGA, R_G = (ROBOT_STATE[name] for name in ("q_j", "dq_j", "omega", "r_g"))
