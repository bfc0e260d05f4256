"""Procedural gaits: the embedded default locomotion source (no data needed).

Nine looping locomotion states {stand, slow, fast} x {straight, left, right} ("stand",
"stand-left", "stand-right" turn in place; "slow", "slow-left", ..., "fast-right") and all 72
ordered transitions between them, in the clip format of :mod:`platform.motion.clip`.

How a clip is made (all at the clip rate, 100 Hz):

1. A command profile per frame: forward speed v (m/s, yaw frame), yaw rate omega (rad/s), step
   frequency f (Hz), duty factor, per-leg phase offsets, swing height, trunk height, and whether
   the legs step at all. A transition blends every number from state A to state B with a
   smoothstep over ``blend_s`` seconds, the phase offsets too, so trot turns into pace without a
   jump in any leg's phase (section 5.2 of the paper: trot for quick starts and higher speed, pace
   at low speed).
2. The trunk is integrated from (v, omega): yaw_{k+1} = yaw_k + omega_k dt, position along the
   mid-step heading; roll and pitch are zero.
3. Contacts from the gait clock Phi (cycles): leg i swings while frac(Phi + offset_i) >= duty.
   A swing runs to its end once begun (so legs land when stepping stops) and none begins while
   the legs do not step.
4. Feet: in stance a foot stays at one world point (zero slip): the nominal foot under its hip,
   placed with the trunk pose at mid-stance (steady state: symmetric excursion about the hip).
   In swing it lifts first, moves horizontally with a quintic smoothstep, and sets down again;
   the height is a smooth bump of ``step_height_m``.
5. Joints by the analytic leg IK of :mod:`platform.motion.kinematics` (feet_ik).

Loops hold an integer number of gait cycles (the cycle must be an integer number of frames), so
frame T would be frame 0 moved by the cycle's rigid displacement: they wrap continuously.
Transitions start at phase 0 of A's loop, after one cycle of A begin to blend, and end one
cycle or more after the blend, at an integer phase of B (the blend's phase increments are
corrected by less than one frame's phase), so they join A's loop end and B's loop start exactly.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from platform import go1
from platform.motion.clip import Clip
from platform.motion.kinematics import feet_ik, feet_world_to_trunk
from platform.motion.rotations import quat_from_euler

SPEEDS: tuple[str, ...] = ("stand", "slow", "fast")
DIRECTIONS: tuple[str, ...] = ("straight", "left", "right")


def state_name(speed: str, direction: str) -> str:
    """'slow' + 'left' -> 'slow-left'; the straight direction has no suffix."""
    return speed if direction == "straight" else f"{speed}-{direction}"


STATE_NAMES: tuple[str, ...] = tuple(state_name(s, d) for s in SPEEDS for d in DIRECTIONS)
TRANSITION_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (a, b) for a, b in itertools.product(STATE_NAMES, STATE_NAMES) if a != b
)


class GaitConfigError(ValueError):
    """A gait configuration value that cannot work: the message names the key."""


@dataclasses.dataclass(frozen=True)
class GaitState:
    """One locomotion state's command and gait (units: m, s, rad, Hz)."""

    name: str
    forward_mps: float
    yaw_rate_radps: float
    stepping: bool  # False only for "stand": the feet never lift
    step_hz: float  # gait cycles per second
    duty: float  # stance fraction of a cycle
    offsets: tuple[float, float, float, float]  # phase offset per leg, FR FL RR RL (cycles)
    step_height_m: float  # swing apex above the ground
    trunk_height_m: float
    gait: str  # "trot", "pace", ...


@dataclasses.dataclass(frozen=True)
class GaitSettings:
    fps: float
    states: dict[str, GaitState]
    blend_s: float
    loop_cycles: int
    stand_loop_s: float
    lift_fraction: float  # share of the swing at each end spent lifting / setting down vertically
    stance_width_m: float  # extra lateral foot offset outside the thigh joint
    stance_forward_m: float  # forward foot offset from the hip
    sway: str = "lipm"  # "lipm": lateral trunk sway of the linear inverted pendulum over the stance feet; "none"


def _get(cfg: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in cfg:
        raise GaitConfigError(f"motion config: missing key '{where}.{key}'")
    return cfg[key]


def _gait_state(speed: str, direction: str, cfg: Mapping[str, Any]) -> GaitState:
    """Build one state from the `gaits` config section (see conf/motion/default.yaml)."""
    spd = _get(_get(cfg, "speeds", "gaits"), speed, "gaits.speeds")
    where = f"gaits.speeds.{speed}"
    gait_name = str(_get(spd, "gait", where))
    patterns = _get(cfg, "patterns", "gaits")
    if gait_name not in patterns:
        raise GaitConfigError(f"motion config: '{where}.gait' is {gait_name!r}; allowed: {', '.join(patterns)}")
    pattern = patterns[gait_name]
    offsets = tuple(float(o) for o in _get(pattern, "offsets", f"gaits.patterns.{gait_name}"))
    duty = float(_get(pattern, "duty", f"gaits.patterns.{gait_name}"))
    if len(offsets) != 4 or not 0.3 <= duty < 1.0:
        raise GaitConfigError(f"motion config: 'gaits.patterns.{gait_name}' needs 4 offsets and duty in [0.3, 1)")
    turn = {"straight": 0.0, "left": 1.0, "right": -1.0}[direction]
    height = float(_get(spd, "step_height_m", where))
    if not 0.05 <= height <= 0.2:
        raise GaitConfigError(f"motion config: '{where}.step_height_m' = {height} not in [0.05, 0.2] m")
    return GaitState(
        name=state_name(speed, direction),
        forward_mps=float(_get(spd, "forward_mps", where)),
        yaw_rate_radps=turn * float(_get(spd, "yaw_rate_radps", where)),
        stepping=not (speed == "stand" and direction == "straight"),
        step_hz=float(_get(spd, "step_hz", where)),
        duty=duty,
        offsets=offsets,  # type: ignore[arg-type]
        step_height_m=height,
        trunk_height_m=float(_get(cfg, "trunk_height_m", "gaits")),
        gait=gait_name,
    )


def gait_settings(cfg: Mapping[str, Any], fps: float = 100.0) -> GaitSettings:
    """Parse the `gaits` section of the motion config; the cycle must be a whole number of frames."""
    states = {}
    for speed, direction in itertools.product(SPEEDS, DIRECTIONS):
        st = _gait_state(speed, direction, cfg)
        frames = fps / st.step_hz
        if abs(frames - round(frames)) > 1e-9:
            raise GaitConfigError(
                f"motion config: 'gaits.speeds.{speed}.step_hz' = {st.step_hz}: a cycle must be a whole number "
                f"of frames at {fps} fps (e.g. 2.0, 2.5, 3.125 Hz)"
            )
        states[st.name] = st
    return GaitSettings(
        fps=fps,
        states=states,
        blend_s=float(_get(cfg, "blend_s", "gaits")),
        loop_cycles=int(_get(cfg, "loop_cycles", "gaits")),
        stand_loop_s=float(_get(cfg, "stand_loop_s", "gaits")),
        lift_fraction=float(_get(cfg, "lift_fraction", "gaits")),
        stance_width_m=float(_get(cfg, "stance_width_m", "gaits")),
        stance_forward_m=float(_get(cfg, "stance_forward_m", "gaits")),
        sway=_sway_mode(cfg),
    )


SWAY_MODES: tuple[str, ...] = ("lipm", "none")


def _sway_mode(cfg: Mapping[str, Any]) -> str:
    mode = str(cfg.get("sway", "lipm"))
    if mode not in SWAY_MODES:
        raise GaitConfigError(f"motion config: 'gaits.sway' is {mode!r}; allowed: {', '.join(SWAY_MODES)}")
    return mode


# --- the command profile ----------------------------------------------------------------------


@dataclasses.dataclass
class Profile:
    """Per-frame commands over a timeline of M frames (arrays (M,) or (M, 4))."""

    v: np.ndarray
    omega: np.ndarray
    dphi: np.ndarray  # gait-clock increment per frame (cycles)
    duty: np.ndarray
    offsets: np.ndarray  # (M, 4)
    step_height: np.ndarray
    height: np.ndarray
    stepping: np.ndarray  # bool

    @staticmethod
    def constant(state: GaitState, frames: int, fps: float, step_hz: float | None = None) -> "Profile":
        one = np.ones(frames)
        return Profile(
            v=state.forward_mps * one,
            omega=state.yaw_rate_radps * one,
            dphi=(step_hz or state.step_hz) / fps * one,
            duty=state.duty * one,
            offsets=np.tile(np.asarray(state.offsets, dtype=float), (frames, 1)),
            step_height=state.step_height_m * one,
            height=state.trunk_height_m * one,
            stepping=np.full(frames, state.stepping),
        )

    @staticmethod
    def concat(parts: list["Profile"]) -> "Profile":
        fields = [f.name for f in dataclasses.fields(Profile)]
        return Profile(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in fields})


def smoothstep(u: np.ndarray) -> np.ndarray:
    """Quintic smoothstep 10u^3 - 15u^4 + 6u^5 on u clipped to [0, 1] (zero slope and curvature at the ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _offsets_towards(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """B's offsets shifted by whole cycles to lie within half a cycle of A's (the shortest blend)."""
    return a + (np.mod(b - a + 0.5, 1.0) - 0.5)


def blend_profile(a: GaitState, b: GaitState, frames: int, fps: float) -> Profile:
    """Commands from A to B over ``frames`` frames, each blended by a smoothstep."""
    w = smoothstep((np.arange(frames) + 0.5) / frames)
    lerp = lambda x, y: (1.0 - w) * x + w * y  # noqa: E731
    hz_a = a.step_hz if a.stepping else b.step_hz
    hz_b = b.step_hz if b.stepping else a.step_hz
    off_a, off_b = np.asarray(a.offsets, float), _offsets_towards(np.asarray(a.offsets, float), np.asarray(b.offsets, float))
    return Profile(
        v=lerp(a.forward_mps, b.forward_mps),
        omega=lerp(a.yaw_rate_radps, b.yaw_rate_radps),
        dphi=lerp(hz_a, hz_b) / fps,
        duty=lerp(a.duty, b.duty),
        offsets=(1.0 - w)[:, None] * off_a + w[:, None] * off_b,
        step_height=lerp(a.step_height_m, b.step_height_m),
        height=lerp(a.trunk_height_m, b.trunk_height_m),
        # stepping starts with the blend when leaving stand and stops at its end when arriving
        stepping=np.full(frames, a.stepping or b.stepping),
    )


# --- from profile to motion ---------------------------------------------------------------------


def integrate_trunk(profile: Profile, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Trunk xy (M, 2) and yaw (M,) integrated from v and omega, starting at the origin, heading +x."""
    dt = 1.0 / fps
    dyaw = profile.omega * dt
    yaw = np.concatenate([[0.0], np.cumsum(dyaw[:-1])])
    mid = yaw + 0.5 * dyaw
    step = profile.v[:, None] * dt * np.stack([np.cos(mid), np.sin(mid)], axis=-1)
    xy = np.concatenate([np.zeros((1, 2)), np.cumsum(step[:-1], axis=0)])
    return xy, yaw


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of a 1-D bool array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def swing_schedule(profile: Profile, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-leg swing mask (M, 4) and swing progress s in [0, 1) (M, 4) from the gait clock.

    ``phi`` (M,) is the clock at each frame; it is evaluated half a frame later so that a
    threshold never falls exactly on a frame (rounding would make cycles differ).
    """
    leg_phase = np.mod(phi[:, None] + 0.5 * profile.dphi[:, None] + profile.offsets, 1.0)
    raw = leg_phase >= profile.duty[:, None]
    progress = (leg_phase - profile.duty[:, None]) / (1.0 - profile.duty[:, None])
    swing = np.zeros_like(raw)
    for leg in range(4):
        for start, end in _runs(raw[:, leg]):
            # a swing runs once begun; none begins without stepping, nor at the very first frame
            if start > 0 and profile.stepping[start]:
                swing[start:end, leg] = True
    return swing, np.where(swing, progress, 0.0)


def _pose_at(xy: np.ndarray, yaw: np.ndarray, t: float) -> tuple[np.ndarray, float]:
    """Trunk xy and yaw at fractional frame t (linear interpolation)."""
    k = min(int(math.floor(t)), len(yaw) - 2)
    u = t - k
    return (1 - u) * xy[k] + u * xy[k + 1], (1 - u) * yaw[k] + u * yaw[k + 1]


def nominal_feet(settings: GaitSettings) -> np.ndarray:
    """Nominal foot xy (4, 2) in the trunk frame: under the thigh joint, plus the configured offsets."""
    side = np.sign(go1.ABDUCTION_OFFSETS)
    x = go1.HIP_OFFSETS[:, 0] + settings.stance_forward_m
    y = go1.HIP_OFFSETS[:, 1] + go1.ABDUCTION_OFFSETS + side * settings.stance_width_m
    return np.stack([x, y], axis=-1)


def _foothold(xy: np.ndarray, yaw: np.ndarray, t: float, nominal: np.ndarray) -> np.ndarray:
    p, psi = _pose_at(xy, yaw, t)
    c, s = math.cos(psi), math.sin(psi)
    return p + np.array([c * nominal[0] - s * nominal[1], s * nominal[0] + c * nominal[1]])


def _stance_pose_time(start: int, end: int, frames: int, stepping_at_end: bool) -> float:
    """Frame whose trunk pose places a stance foot: mid-stance; the timeline's first stance takes
    its first frame, the last one the final frame when the legs stop there (the trunk at rest)."""
    if end == frames:
        return frames - 1.0 if not stepping_at_end else float(start)
    return 0.0 if start == 0 else 0.5 * (start + end - 1)


def foot_trajectories(profile: Profile, phi: np.ndarray, settings: GaitSettings) -> tuple[np.ndarray, np.ndarray]:
    """World foot-centre positions (M, 4, 3) and the stance mask (M, 4).

    Stance: the foot rests at the nominal point of the trunk pose at mid-stance (the first and
    last stance of the timeline take the pose at the timeline's ends). Swing: vertical lift for
    ``lift_fraction`` of the swing, horizontal quintic move, vertical set-down; the height is
    ``step_height * sin^2(pi s)`` (zero slope at lift-off and touch-down).
    """
    xy, yaw = integrate_trunk(profile, settings.fps)
    m = len(yaw)
    swing, s = swing_schedule(profile, phi)
    nominal = nominal_feet(settings)
    feet = np.zeros((m, 4, 3))
    feet[..., 2] = go1.FOOT_RADIUS
    a = settings.lift_fraction
    for leg in range(4):
        stances = _runs(~swing[:, leg])
        holds = []
        for start, end in stances:
            t = _stance_pose_time(start, end, m, bool(profile.stepping[-1]))
            holds.append(_foothold(xy, yaw, t, nominal[leg]))
            feet[start:end, leg, :2] = holds[-1]
        feet[stances[-1][1] :, leg, :2] = holds[-1]  # a swing cut off by the timeline's end
        for (s0, e0), (s1, _e1), h0, h1 in zip(stances, stances[1:], holds, holds[1:]):
            u = smoothstep((s[e0:s1, leg] - a) / (1.0 - 2.0 * a))[:, None]
            feet[e0:s1, leg, :2] = (1.0 - u) * h0 + u * h1
            sw = s[e0:s1, leg]
            feet[e0:s1, leg, 2] += profile.step_height[e0:s1] * np.sin(np.pi * sw) ** 2
    return feet, ~swing


GRAVITY = 9.81  # m/s^2


def _periodic_extension(x: np.ndarray, head: int, tail: int, reps: int) -> np.ndarray:
    """x (M,) with ``reps`` copies of its second ``head`` frames (the first cycle of a timeline has no
    swing that began before it) before it and of its last ``tail`` frames after it."""
    first = x[head : 2 * head] if len(x) >= 2 * head else x[:head]
    return np.concatenate([np.tile(first, reps), x, np.tile(x[-tail:], reps)])


def _smoothed(p: np.ndarray, head: int, tail: int, w: float, dt: float) -> np.ndarray:
    """p (M,) convolved with the normalized kernel exp(-w |t|), p extended periodically past its ends."""
    half = int(math.ceil(12.0 / (w * dt)))  # kernel support: exp(-12) of its peak
    j = np.arange(-half, half + 1)
    kernel = np.exp(-w * np.abs(j) * dt)
    kernel /= kernel.sum()
    reps = int(math.ceil(half / min(head, tail))) + 1
    ext = _periodic_extension(p, head, tail, reps)
    return np.convolve(ext, kernel, mode="same")[reps * head : reps * head + len(p)]


def _period(dphi: float) -> int:
    return max(1, int(round(1.0 / dphi))) if dphi > 0 else 1


def lateral_sway(stance: np.ndarray, profile: Profile, settings: GaitSettings, keep: slice = slice(None)) -> np.ndarray:
    """(M,) sideways trunk offset (m, yaw frame, + left) of the linear inverted pendulum over the
    stance feet: the bounded solution of y'' = w^2 (y - p), w^2 = g / trunk height, where p (M,) is
    the mean lateral offset (trunk frame, nominal) of the feet in stance.

    The bounded solution is p smoothed by the kernel (w / 2) exp(-w |t|): the trunk leans over the
    supporting side, furthest at mid-support. A trot (diagonal pairs, p = 0) and the stand do not
    sway; a pace (lateral pairs, p = +-0.13 m) sways by 5 cm, as the physics makes any trunk do that
    is carried by one side at a time (without it a replay of a pace swings sideways at 0.2 m/s rms
    against a reference that goes straight: platform/learning/README.md). The timeline's second and
    last gait cycles are repeated beyond its ends (its padding is steady loops), so a state's loop
    sways periodically. The solution anticipates (the pendulum leans before the stepping changes),
    so in a transition cut at ``keep`` the sway is faded, over its first and last gait cycle, into
    the steady sway of the loops it joins: its first and last frames equal theirs exactly.
    """
    if settings.sway == "none":
        return np.zeros(len(stance))
    lateral = nominal_feet(settings)[:, 1]
    count = stance.sum(axis=1)
    p = np.where(count > 0, (stance * lateral).sum(axis=1) / np.maximum(count, 1), 0.0)
    w = math.sqrt(GRAVITY / float(np.mean(profile.height)))
    dt = 1.0 / settings.fps
    m = len(p)
    head, tail = _period(profile.dphi[0]), _period(profile.dphi[-1])
    y = _smoothed(p, head, tail, w, dt)
    start, stop, _ = keep.indices(m)
    if (start, stop) != (0, m):  # a clip cut from the timeline: its ends join the steady loops exactly
        k = np.arange(m)
        steady_a = _smoothed(p[head + (k - head) % head] if m >= 2 * head else p[k % head], head, head, w, dt)
        steady_b = _smoothed(p[m - tail + (k - (m - tail)) % tail], tail, tail, w, dt)
        fade_a = 1.0 - smoothstep((k - start) / head)  # 1 at the cut's first frame, 0 one cycle later
        fade_b = smoothstep((k - (stop - 1 - tail)) / tail)  # 0 one cycle before its last frame, 1 there
        y = y + fade_a * (steady_a - y)
        y = y + fade_b * (steady_b - y)
    return y


def motion_from_profile(
    profile: Profile, phi: np.ndarray, settings: GaitSettings, name: str, keep: slice = slice(None)
) -> dict[str, np.ndarray]:
    """Trunk pose, joints (IK) and stance of a timeline: base_pos (M,3), base_quat (M,4), joint_pos (M,12), stance (M,4).

    Every foot in the frames ``keep`` (the part cut into a clip) must be within its leg's reach.
    """
    xy, yaw = integrate_trunk(profile, settings.fps)
    feet, stance = foot_trajectories(profile, phi, settings)  # footholds from the trunk path without sway
    sway = lateral_sway(stance, profile, settings, keep)
    xy = xy + sway[:, None] * np.stack([-np.sin(yaw), np.cos(yaw)], axis=-1)
    base_pos = np.concatenate([xy, profile.height[:, None]], axis=-1)
    zero = np.zeros_like(yaw)
    base_quat = quat_from_euler(zero, zero, yaw)
    joints = joints_by_ik(
        base_pos, base_quat, feet, f"gait {name}", "lower the speed or yaw rate, or raise the step frequency", GaitConfigError, keep
    )
    return {"base_pos": base_pos, "base_quat": base_quat, "joint_pos": joints, "stance": stance}


def joints_by_ik(
    base_pos: np.ndarray,
    base_quat: np.ndarray,
    feet_world: np.ndarray,
    what: str,
    hint: str,
    error: type[ValueError],
    keep: slice = slice(None),
) -> np.ndarray:
    """Joint positions (T, 12) putting the foot centres at feet_world (T, 4, 3) for the trunk pose
    (base_pos (T, 3), base_quat (T, 4)); a foot out of reach in frames ``keep`` raises ``error``
    naming ``what``, the foot, the frame and ``hint``."""
    ik = feet_ik(feet_world_to_trunk(base_pos, base_quat, feet_world))
    reachable, miss = ik.reachable[keep], ik.error[keep]
    if not np.all(reachable):
        frame, leg = (int(i) for i in np.argwhere(~reachable)[0])
        raise error(f"{what}: foot {go1.LEGS[leg]} out of the leg's reach at frame {frame} ({miss[frame, leg]:.3f} m); {hint}")
    return ik.joints


def _anchor(motion: dict[str, np.ndarray], start: int, end: int, yaw: np.ndarray) -> dict[str, np.ndarray]:
    """Cut frames [start, end) and move them rigidly so the first frame sits at x = y = 0, heading +x."""
    psi = yaw[start]
    c, s = math.cos(-psi), math.sin(-psi)
    pos = motion["base_pos"][start:end].copy()
    rel = pos[:, :2] - pos[0, :2]
    pos[:, :2] = np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], axis=-1)
    zero = np.zeros(end - start)
    quat = quat_from_euler(zero, zero, yaw[start:end] - psi)
    return {"base_pos": pos, "base_quat": quat, "joint_pos": motion["joint_pos"][start:end], "stance": motion["stance"][start:end]}


def _clip(name: str, motion: dict[str, np.ndarray], fps: float, loop: bool) -> Clip:
    return Clip(name, "synthetic", fps, loop, motion["base_pos"], motion["base_quat"], motion["joint_pos"]).validate(name)


def _cycle_frames(state: GaitState, fps: float) -> int:
    return int(round(fps / state.step_hz))


def state_clip(name: str, settings: GaitSettings) -> tuple[Clip, np.ndarray]:
    """The looping clip of one state and its stance mask (T, 4): whole cycles cut from a steady timeline."""
    st = settings.states[name]
    if not st.stepping:
        frames = int(round(settings.stand_loop_s * settings.fps))
        profile = Profile.constant(st, frames, settings.fps)
        motion = motion_from_profile(profile, np.zeros(frames), settings, name)
        return _clip(name, motion, settings.fps, True), motion["stance"]
    period = _cycle_frames(st, settings.fps)
    pad, body = 2 * period, settings.loop_cycles * period
    profile = Profile.constant(st, 2 * pad + body, settings.fps)
    phi = (np.arange(2 * pad + body) - pad) / period  # integer at the loop's first frame
    motion = motion_from_profile(profile, phi, settings, name, slice(pad, pad + body))
    _, yaw = integrate_trunk(profile, settings.fps)
    cut = _anchor(motion, pad, pad + body, yaw)
    return _clip(name, cut, settings.fps, True), cut["stance"]


def _transition_profile(a: GaitState, b: GaitState, settings: GaitSettings) -> tuple[Profile, np.ndarray, int, int]:
    """The timeline of A -> B: padding, lead-in, blend, tail, padding; clock; clip start and end frames."""
    fps = settings.fps
    hz_a = a.step_hz if a.stepping else b.step_hz
    hz_b = b.step_hz if b.stepping else a.step_hz
    per_a, per_b = int(round(fps / hz_a)), int(round(fps / hz_b))
    pad_a = Profile.constant(a, 2 * per_a, fps, step_hz=hz_a)
    lead = Profile.constant(a, per_a if a.stepping else per_a // 2, fps, step_hz=hz_a)
    blend = blend_profile(a, b, int(round(settings.blend_s * fps)), fps)
    # the tail: at least 1.5 cycles of B, then up to the next whole cycle of the clock
    phase_after_blend = (len(lead.v) * hz_a / fps) + float(np.sum(blend.dphi))
    tail_n = per_b + per_b // 2
    if b.stepping:
        to_integer = (-(phase_after_blend + tail_n / per_b)) % 1.0
        extra = int(math.floor(to_integer * per_b + 1e-9))
        tail_n += extra
        correction = to_integer - extra / per_b  # < one frame's phase, spread over the blend
        bump = np.sin(np.pi * (np.arange(len(blend.dphi)) + 0.5) / len(blend.dphi)) ** 2
        blend.dphi = blend.dphi + correction * bump / bump.sum()
    tail_b = Profile.constant(b, tail_n, fps, step_hz=hz_b)
    tail_b.stepping[:] = b.stepping  # into stand: swings begun in the blend finish, none begin
    pad_b = Profile.constant(b, 2 * per_b, fps, step_hz=hz_b)
    profile = Profile.concat([pad_a, lead, blend, tail_b, pad_b])
    phi = np.concatenate([[0.0], np.cumsum(profile.dphi[:-1])])
    start = len(pad_a.v)
    phi -= phi[start]  # the clock is 0 at the clip's first frame, like A's loop
    end = start + len(lead.v) + len(blend.v) + tail_n
    return profile, phi, start, end


def transition_clip(a_name: str, b_name: str, settings: GaitSettings) -> tuple[Clip, np.ndarray]:
    """The clip of the transition A -> B (not looping) and its stance mask."""
    a, b = settings.states[a_name], settings.states[b_name]
    profile, phi, start, end = _transition_profile(a, b, settings)
    name = f"{a_name}->{b_name}"
    motion = motion_from_profile(profile, phi, settings, name, slice(start, end))
    _, yaw = integrate_trunk(profile, settings.fps)
    cut = _anchor(motion, start, end, yaw)
    return _clip(name, cut, settings.fps, False), cut["stance"]


def generate(cfg: Mapping[str, Any], fps: float = 100.0, progress: bool = False) -> tuple[dict[str, Clip], dict[tuple[str, str], Clip]]:
    """All nine looping states and all 72 transitions from the `gaits` config section."""
    settings = gait_settings(cfg, fps)
    states = {n: state_clip(n, settings)[0] for n in STATE_NAMES}
    pairs = TRANSITION_PAIRS
    if progress:
        from tqdm import tqdm

        pairs = tqdm(pairs, desc="gait transitions", leave=False)
    transitions = {(a, b): transition_clip(a, b, settings)[0] for a, b in pairs}
    return states, transitions
