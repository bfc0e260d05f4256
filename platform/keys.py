"""Every TensorDict key of the project, in one place (no string keys scattered through the code).

Components take the keys they read and write as a dataclass field default, so a user can
re-route them (TorchRL's ``_AcceptedKeys`` + ``set_keys`` pattern).
"""

from __future__ import annotations

# --- environment: observation and action -------------------------------------------------------
OBSERVATION = "observation"  # (B, 30 + 19 * pad_to): robot state, then the reference window
ROBOT_STATE = "robot_state"  # (B, 30): q_j, dq_j, trunk angular velocity (trunk frame), r_g
REFERENCE_WINDOW = "reference_window"  # (B, pad_to, 19): x_ref frames t+1 .. t+N, zero-padded
PRIVILEGED = "privileged"  # (B, P): simulator state for an asymmetric critic (lin. vel., friction, ...)
ACTION = "action"  # (B, 12): desired joint positions q_j_des (after the action transform)

# --- environment: bookkeeping -------------------------------------------------------------------
REWARD = "reward"  # (B, 1)
DONE = "done"  # (B, 1) terminated | truncated
TERMINATED = "terminated"  # (B, 1) fall or drift from the reference
TRUNCATED = "truncated"  # (B, 1) time limit or end of a non-looping clip
REWARD_TERMS = "reward_terms"  # sub-tensordict: one (B, 1) entry per term, e.g. ("reward_terms", "r_v")
CLIP_INDEX = "clip_index"  # (B,) int64: clip each environment tracks
CLIP_TIME = "clip_time"  # (B,) int64: frame index on that clip (100 Hz)
SKILL_INDEX = "skill_index"  # (B,) int64: skill of that clip (locomotion, kick, jump, ...)
STEP_COUNT = "step_count"  # (B, 1) int64: policy steps since the episode began
DIVERGED = "diverged"  # (B, 1) bool: the physics of this environment went unstable and was reset
FOOT_CONTACT = "foot_contact"  # (B, 4) bool: per-foot ground contact, joint order FR FL RR RL
BASE_VELOCITY = "base_velocity"  # (B, 3): forward, lateral (yaw frame) velocity and yaw rate
REFERENCE = "reference"  # (B, 19): the x_ref frame this step's reward compared the robot against
IS_INIT = "is_init"  # (B, 1) bool: first step of an episode (recurrent state reset)

# --- policy ---------------------------------------------------------------------------------------
LOC = "loc"
SCALE = "scale"
SAMPLE_LOG_PROB = "sample_log_prob"
STATE_VALUE = "state_value"
ADVANTAGE = "advantage"
VALUE_TARGET = "value_target"
POLICY_HIDDEN = ("recurrent_state", "policy_h")
POLICY_CELL = ("recurrent_state", "policy_c")
CRITIC_HIDDEN = ("recurrent_state", "critic_h")
CRITIC_CELL = ("recurrent_state", "critic_c")
NEXT = "next"

# --- learning (platform/learning): intermediate policy/critic entries -----------------------------
OBSERVATION_NORM = "observation_norm"  # (B, obs_dim): OBSERVATION after the running normalizer
PRIVILEGED_NORM = "privileged_norm"  # (B, P): PRIVILEGED after its running normalizer
CRITIC_INPUT = "critic_input"  # (B, obs_dim [+ P]): what the value network reads
POLICY_ENCODED = "policy_encoded"  # (B, model.encoder): the actor's input projection (model.encoder > 0)
CRITIC_ENCODED = "critic_encoded"  # (B, model.encoder): the critic's
POLICY_FEATURES = "policy_features"  # (B, hidden): last LSTM layer output of the actor
CRITIC_FEATURES = "critic_features"  # (B, hidden): last LSTM layer output of the critic
