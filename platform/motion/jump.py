"""The forward jump by trajectory optimization (paper, sections 3.3 and 5.3).

Direct collocation (trapezoidal, one node per 100 Hz frame) on a floating-base single rigid body
of the Go1's total mass with four foot contact forces, solved by CasADi + IPOPT:

    state x = (p (3, world, m), theta (3, roll pitch yaw, rad), v (3, m/s), omega (3, world, rad/s))
    inputs u = f_i (4 x 3, world, N), one per foot
    m dv/dt = sum_i f_i + m g
    d(I_w omega)/dt = I_w domega/dt + omega x (I_w omega) = sum_i (r_i - p) x f_i,  I_w = R I_b R^T
    dtheta/dt = E(theta)^-1 omega                     (Z-Y-X Euler rates)

Contact schedule (fixed durations): stance (all four feet on their stand footholds, push off),
flight (no force), landing (all four feet on the footholds moved ``distance_m`` forward). In
contact: unilateral normal force 0 <= f_z <= f_max, linearized friction pyramid
|f_x|, |f_y| <= mu f_z, and kinematic reachability: each foot within a box around its hip
(expressed in the yaw frame). Boundary: rest in the stand pose at x = 0, rest in the stand pose
at x = distance_m. Objective: force effort plus force smoothness plus angular rate.

Afterwards the feet in flight follow a smooth tuck in the trunk frame from take-off to landing
placement, and joints come from the analytic leg IK, which must stay within limits.

The solution is cached: ``<cache_dir>/jump-<hash>.npz`` (+ ``.json`` with solver status,
iterations and the dynamics residual), the hash taken over the config, the stand pose and this
file's code; an unchanged input is loaded instead of solved again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from platform.motion.rotations import quat_to_matrix
from platform import go1
from platform.motion.clip import Clip
from platform.motion.gaits import joints_by_ik, smoothstep
from platform.motion.kick import plain_mapping
from platform.motion.kinematics import feet_world_to_trunk
from platform.motion.retarget import config_from_mapping
from platform.motion.rotations import quat_from_euler
from platform.files import written_whole

GRAVITY = 9.81


class JumpConfigError(ValueError):
    """A jump configuration value that cannot work: the message names the key."""


@dataclasses.dataclass(frozen=True)
class JumpConfig:
    distance_m: float = 0.45
    stance_s: float = 0.35  # push-off
    flight_s: float = 0.25
    landing_s: float = 0.45
    rest_s: float = 0.3  # still stand before and after
    mass_kg: float = go1.TOTAL_MASS
    mu: float = 0.3  # friction coefficient of the pyramid: below the lowest ground friction the randomization draws (0.4)
    max_force_n: float = 250.0  # per foot, normal
    reach_box_m: tuple[float, float] = (0.12, 0.06)  # x, y half sizes around the stand foothold, trunk frame
    reach_z_m: tuple[float, float] = (-0.34, -0.16)  # ground contact point below the trunk origin, trunk frame
    min_height_m: float = 0.15  # trunk height never below
    tuck_m: float = 0.06  # feet pulled up (trunk frame) in flight
    effort_weight: float = 1e-4
    smooth_weight: float = 1e-3
    rate_weight: float = 1.0
    max_iter: int = 1000
    cache_dir: str | None = None  # default: <motion.cache_dir>/jump

    @staticmethod
    def from_mapping(cfg: Mapping[str, Any]) -> "JumpConfig":
        """From the `jump` config section; an unknown key or a non-positive size is an error naming it."""
        jc = config_from_mapping(JumpConfig, plain_mapping(cfg), "jump")
        for key in ("distance_m", "stance_s", "flight_s", "landing_s", "mass_kg", "mu", "max_force_n"):
            if not getattr(jc, key) > 0:
                raise JumpConfigError(f"motion config: 'jump.{key}' must be > 0, got {getattr(jc, key)}")
        return jc


@dataclasses.dataclass(frozen=True)
class JumpResult:
    clip: Clip
    report: dict[str, Any]  # status, iterations, dynamics_residual, solve_s, forward_displacement_m, ...
    cached: bool
    forces: np.ndarray  # (T, 4, 3) contact forces, N, world
    contact: np.ndarray  # (T, 4) bool, the schedule


def body_inertia() -> np.ndarray:
    """Composite inertia (3, 3) of the Go1 about the trunk origin in the stand pose, trunk frame.

    Trunk: its principal inertia (go1.md) in trunk axes (the inertia frame swaps x and z:
    Ixx 0.0168, Iyy 0.0630, Izz 0.0717); each leg link a point mass at its stand-pose position.
    """
    inertia = np.diag([0.0168101, 0.0630105, 0.0716565])
    for leg in range(4):
        hip = go1.HIP_OFFSETS[leg]
        side = np.array([0.0, go1.ABDUCTION_OFFSETS[leg], 0.0])
        for mass, r in ((0.68, hip), (1.009, hip + side + [0, 0, -0.1]), (0.195862, hip + side + [0.1, 0, -0.2])):
            inertia += mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return inertia


def _schedule(jc: JumpConfig, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per node: phase (0 stance, 1 flight, 2 landing) and contact (N+1,) over the optimized part."""
    n = [int(round(s * fps)) for s in (jc.stance_s, jc.flight_s, jc.landing_s)]
    phase = np.concatenate([np.zeros(n[0]), np.ones(n[1]), np.full(n[2] + 1, 2)]).astype(int)
    return phase, phase != 1


def _rot(theta: Any, ca: Any) -> Any:
    """Rotation matrix of Z-Y-X Euler angles (roll, pitch, yaw), CasADi."""
    r, p, y = theta[0], theta[1], theta[2]
    rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, ca.cos(r), -ca.sin(r)), ca.horzcat(0, ca.sin(r), ca.cos(r)))
    ry = ca.vertcat(ca.horzcat(ca.cos(p), 0, ca.sin(p)), ca.horzcat(0, 1, 0), ca.horzcat(-ca.sin(p), 0, ca.cos(p)))
    rz = ca.vertcat(ca.horzcat(ca.cos(y), -ca.sin(y), 0), ca.horzcat(ca.sin(y), ca.cos(y), 0), ca.horzcat(0, 0, 1))
    return rz @ ry @ rx


def _dynamics(ca: Any, jc: JumpConfig, inertia: np.ndarray) -> Any:
    """CasADi function f(x (12), u (12), feet (12)) -> dx/dt (12)."""
    x, u, feet = ca.SX.sym("x", 12), ca.SX.sym("u", 12), ca.SX.sym("feet", 12)
    p, theta, v, omega = x[0:3], x[3:6], x[6:9], x[9:12]
    rot = _rot(theta, ca)
    i_w = rot @ inertia @ rot.T
    force = ca.SX.zeros(3)
    torque = ca.SX.zeros(3)
    for i in range(4):
        f_i = u[3 * i : 3 * i + 3]
        force += f_i
        torque += ca.cross(feet[3 * i : 3 * i + 3] - p, f_i)
    dv = force / jc.mass_kg + ca.vertcat(0, 0, -GRAVITY)
    domega = ca.solve(i_w, torque - ca.cross(omega, i_w @ omega))
    euler_rate = _euler_rate_map(ca, theta) @ omega
    return ca.Function("f", [x, u, feet], [ca.vertcat(v, euler_rate, dv, domega)])


def _euler_rate_map(ca: Any, theta: Any) -> Any:
    """Matrix mapping world angular velocity to Z-Y-X Euler rates (roll, pitch, yaw)."""
    p, y = theta[1], theta[2]
    cy, sy, cp, tp = ca.cos(y), ca.sin(y), ca.cos(p), ca.tan(p)
    return ca.vertcat(
        ca.horzcat(cy / cp, sy / cp, 0),
        ca.horzcat(-sy, cy, 0),
        ca.horzcat(cy * tp, sy * tp, 1),
    )


def _footholds(stand_feet_xy: np.ndarray, jc: JumpConfig, phase: np.ndarray) -> np.ndarray:
    """Contact points (N+1, 4, 3) on the ground: stand footholds, moved forward for landing."""
    feet = np.zeros((len(phase), 4, 3))
    feet[..., :2] = stand_feet_xy
    feet[phase == 2, :, 0] += jc.distance_m
    return feet


def solve(jc: JumpConfig, stand_feet_xy: np.ndarray, trunk_height_m: float, fps: float) -> dict[str, Any]:
    """Solve the collocation problem; returns arrays x (N+1, 12), u (N+1, 12), feet, phase and the report."""
    import casadi as ca

    phase, contact = _schedule(jc, fps)
    n, dt = len(phase), 1.0 / fps
    feet = _footholds(stand_feet_xy, jc, phase)
    f = _dynamics(ca, jc, body_inertia())
    opti = ca.Opti()
    x, u = opti.variable(12, n), opti.variable(12, n)
    start = np.concatenate([[0.0, 0.0, trunk_height_m], np.zeros(9)])
    goal = start.copy()
    goal[0] = jc.distance_m
    opti.subject_to(x[:, 0] == start)
    opti.subject_to(x[:, -1] == goal)
    cost = 0
    nominal = stand_feet_xy  # (4, 2) stand foot xy in the trunk frame
    for k in range(n):
        if k + 1 < n:
            dx = f(x[:, k], u[:, k], feet[k].reshape(-1)) + f(x[:, k + 1], u[:, k + 1], feet[k + 1].reshape(-1))
            opti.subject_to(x[:, k + 1] - x[:, k] == 0.5 * dt * dx)
            cost += jc.smooth_weight * ca.sumsqr(u[:, k + 1] - u[:, k])
        cost += dt * (jc.effort_weight * ca.sumsqr(u[:, k]) + jc.rate_weight * ca.sumsqr(x[9:12, k]))
        opti.subject_to(x[2, k] >= jc.min_height_m)
        for i in range(4):
            fi = u[3 * i : 3 * i + 3, k]
            if not contact[k]:
                opti.subject_to(fi == 0)
                continue
            opti.subject_to(opti.bounded(0, fi[2], jc.max_force_n))
            opti.subject_to(opti.bounded(-jc.mu * fi[2], fi[0], jc.mu * fi[2]))
            opti.subject_to(opti.bounded(-jc.mu * fi[2], fi[1], jc.mu * fi[2]))
            # reachability: the foot within a box around its stand placement, in the trunk's yaw frame
            rot = _rot(x[3:6, k], ca)
            rel = rot.T @ (ca.DM(feet[k, i]) - x[0:3, k])
            (bx, by), (z_lo, z_hi) = jc.reach_box_m, jc.reach_z_m
            opti.subject_to(opti.bounded(nominal[i, 0] - bx, rel[0], nominal[i, 0] + bx))
            opti.subject_to(opti.bounded(nominal[i, 1] - by, rel[1], nominal[i, 1] + by))
            opti.subject_to(opti.bounded(z_lo, rel[2], z_hi))
    opti.minimize(cost)
    # initial guess: a straight-line trunk, weight shared on the feet in contact
    t = np.linspace(0.0, 1.0, n)
    x0 = np.zeros((12, n))
    x0[0] = jc.distance_m * smoothstep(t)
    x0[2] = trunk_height_m
    u0 = np.zeros((12, n))
    u0[2::3] = np.where(contact, jc.mass_kg * GRAVITY / 4, 0.0)
    opti.set_initial(x, x0)
    opti.set_initial(u, u0)
    opti.solver("ipopt", {"print_time": False, "expand": True}, {"print_level": 0, "sb": "yes", "max_iter": jc.max_iter, "tol": 1e-9})
    began = time.perf_counter()
    try:
        sol = opti.solve()
        xs, us = np.array(sol.value(x)), np.array(sol.value(u))
    except RuntimeError:
        xs, us = np.array(opti.debug.value(x)), np.array(opti.debug.value(u))
    stats = opti.stats()
    residual = dynamics_residual(xs.T, us.T, feet, jc, fps)
    drift = rollout_drift(xs.T, us.T, feet, jc, fps)
    return {
        "x": xs.T,
        "u": us.T,
        "feet": feet,
        "phase": phase,
        "report": {
            "status": str(stats.get("return_status")),
            "success": bool(stats.get("success")),
            "iterations": int(stats.get("iter_count", -1)),
            "dynamics_residual": residual,
            "rk4_rollout_drift_m": drift,
            "solve_s": time.perf_counter() - began,
            "nodes": n,
        },
    }


def rollout_drift(xs: np.ndarray, us: np.ndarray, feet: np.ndarray, jc: JumpConfig, fps: float, substeps: int = 8) -> float:
    """Independent check of the discretization: integrate the rigid body with RK4 (``substeps`` per
    frame, forces linear between nodes) from the first node and return the largest trunk position
    error (m) against the collocation solution over all nodes."""
    import casadi as ca

    f = _dynamics(ca, jc, body_inertia())
    rate = lambda x, u, p: np.array(f(x, u, p)).ravel()  # noqa: E731
    h = 1.0 / (fps * substeps)
    x, worst = xs[0].copy(), 0.0
    for k in range(len(xs) - 1):
        p = feet[k].reshape(-1)  # contact points are constant within an interval
        for j in range(substeps):
            a, b, c = (j / substeps, (j + 0.5) / substeps, (j + 1) / substeps)
            ua, ub, uc = ((1 - t) * us[k] + t * us[k + 1] for t in (a, b, c))
            k1 = rate(x, ua, p)
            k2 = rate(x + 0.5 * h * k1, ub, p)
            k3 = rate(x + 0.5 * h * k2, ub, p)
            k4 = rate(x + h * k3, uc, p)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst = max(worst, float(np.linalg.norm(x[:3] - xs[k + 1, :3])))
    return worst


def dynamics_residual(xs: np.ndarray, us: np.ndarray, feet: np.ndarray, jc: JumpConfig, fps: float) -> float:
    """Max collocation defect |x_{k+1} - x_k - dt/2 (f_k + f_{k+1})| over nodes and states, on the solution."""
    import casadi as ca

    f = _dynamics(ca, jc, body_inertia())
    rates = np.stack([np.array(f(xs[k], us[k], feet[k].reshape(-1))).ravel() for k in range(len(xs))])
    defect = xs[1:] - xs[:-1] - 0.5 / fps * (rates[1:] + rates[:-1])
    return float(np.abs(defect).max())


# --- from the solution to a clip ------------------------------------------------------------------


def _flight_feet(base_pos: np.ndarray, base_quat: np.ndarray, feet: np.ndarray, phase: np.ndarray, tuck_m: float) -> np.ndarray:
    """Foot-centre positions (N+1, 4, 3), world: footholds in contact, a tucked swing in the trunk frame in flight."""
    centres = feet + np.array([0.0, 0.0, go1.FOOT_RADIUS])
    local = feet_world_to_trunk(base_pos, base_quat, centres)
    flight = np.flatnonzero(phase == 1)
    k0, k1 = flight[0] - 1, flight[-1] + 1  # take-off and touch-down nodes
    s = (flight - k0) / (k1 - k0)
    u = smoothstep(s)[:, None, None]
    local[flight] = (1.0 - u) * local[k0] + u * local[k1]
    local[flight, :, 2] += tuck_m * np.sin(np.pi * s)[:, None] ** 2
    return np.einsum("tij,tkj->tki", quat_to_matrix(base_quat), local) + base_pos[:, None, :]


def _to_clip(sol: dict[str, Any], jc: JumpConfig, fps: float) -> Clip:
    """Trunk from the solution (padded with rest), feet as in :func:`_flight_feet`, joints by IK."""
    xs, phase = sol["x"], sol["phase"]
    rest = int(round(jc.rest_s * fps))
    pad = lambda a: np.concatenate([np.repeat(a[:1], rest, 0), a, np.repeat(a[-1:], rest, 0)])  # noqa: E731
    base_pos = pad(xs[:, 0:3])
    base_quat = pad(quat_from_euler(xs[:, 3], xs[:, 4], xs[:, 5]))
    phase_p = np.concatenate([np.zeros(rest, int), phase, np.full(rest, 2)])
    feet = pad(sol["feet"])
    centres = _flight_feet(base_pos, base_quat, feet, phase_p, jc.tuck_m)
    hint = "tighten jump.reach_box_m / jump.reach_z_m or lower jump.tuck_m"
    joints = joints_by_ik(base_pos, base_quat, centres, "jump", hint, JumpConfigError)
    return Clip("jump", "trajopt", fps, False, base_pos, base_quat, joints, skill="jump").validate("jump")


def cache_key(jc: JumpConfig, stand_feet_xy: np.ndarray, trunk_height_m: float, fps: float) -> str:
    """Hash of every input of a solve: the config, the stand pose, the rate, this file's code, CasADi's version."""
    import casadi as ca

    inputs = {k: v for k, v in dataclasses.asdict(jc).items() if k != "cache_dir"}
    blob = json.dumps([inputs, np.round(stand_feet_xy, 9).tolist(), trunk_height_m, fps, ca.__version__], sort_keys=True)
    digest = hashlib.sha256(blob.encode())
    digest.update(Path(__file__).read_bytes())
    return digest.hexdigest()[:16]


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with written_whole(path, ".npz.tmp") as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def _load_cached(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as data:
        return {"x": data["x"], "u": data["u"], "feet": data["feet"], "phase": data["phase"], "report": json.loads(str(data["report"]))}


def jump_clip(cfg: Mapping[str, Any], cache_dir: Path, stand_feet_xy: np.ndarray, trunk_height_m: float, fps: float = 100.0) -> JumpResult:
    """The jump clip (source "trajopt", skill "jump"), from the cache when its inputs are unchanged.

    stand_feet_xy: (4, 2) the stand footholds in the trunk frame (gaits.nominal_feet), so the jump
    starts and ends in the gait generator's stand pose; trunk_height_m: the stand trunk height.
    """
    jc = JumpConfig.from_mapping(cfg)
    path = Path(cache_dir) / f"jump-{cache_key(jc, stand_feet_xy, trunk_height_m, fps)}.npz"
    sol = _load_cached(path)
    cached = sol is not None
    if sol is None:
        sol = solve(jc, stand_feet_xy, trunk_height_m, fps)
        if not sol["report"]["success"]:
            raise JumpConfigError(f"jump: IPOPT did not converge ({sol['report']['status']}); report {sol['report']}")
        arrays = {k: sol[k] for k in ("x", "u", "feet", "phase")}
        _write_npz(path, arrays | {"report": np.array(json.dumps(sol["report"]))})
    clip = _to_clip(sol, jc, fps)
    rest = int(round(jc.rest_s * fps))
    forces = np.zeros((clip.num_frames, 4, 3))
    forces[rest : rest + len(sol["u"])] = sol["u"].reshape(-1, 4, 3)
    forces[:rest, :, 2] = forces[-rest:, :, 2] = jc.mass_kg * GRAVITY / 4
    contact = np.concatenate([np.ones(rest, bool), sol["phase"] != 1, np.ones(rest, bool)])
    report = dict(sol["report"]) | {
        "cached": cached,
        "cache_file": str(path),
        "forward_displacement_m": float(clip.base_pos[-1, 0] - clip.base_pos[0, 0]),
        "flight_s": float(np.sum(~contact) / fps),
        "max_height_m": float(clip.base_pos[:, 2].max()),
    }
    return JumpResult(clip=clip, report=report, cached=cached, forces=forces, contact=np.repeat(contact[:, None], 4, 1))
