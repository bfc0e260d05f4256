"""The animation state machine (paper, section 3.4): commands in, one reference frame per 100 Hz step out.

Graph (from the library): nine looping locomotion states, the transitions between them, and the
skills (kick, jump), reachable only from and back to "stand". A command names a state or a skill;
it may arrive at any time (``sm.command("fast-left")``) and takes effect at the current clip's next
exit point:

- in a loop, at every frame that repeats the loop's first frame (each gait-cycle start; every
  frame of the static stand) and at the wrap; the next clip's first frame then coincides with
  that frame, so the switch is exact;
- a transition or a skill plays to its end; a loop is then entered at the frame that best
  continues it (matching joints and joint velocities: the matching phase).

A route to a state not directly connected follows the shortest path in the transition graph; a
skill routes through "stand" (a kick commanded while trotting goes fast -> stand, kick, stand).
After a skill the command falls back to "stand".

Every clip is placed in the world by a planar rigid motion (yaw + x, y) so that its entry frame
continues the trunk's pose: the reference is continuous in position, heading and phase across
clip boundaries. Height, roll, pitch and joints are the clip's own.

A frame is the clip format's per-step content: base position (3), base quaternion (4, w x y z),
joint positions (12) = 19 numbers; x_ref follows from :func:`platform.motion.clip.derive`.
``window(n)`` gives x_ref for frames t+1 .. t+n (the machine looks ahead in its plan; a new
command drops the look-ahead and re-plans from the current frame). Deterministic for a given
command sequence and seed (the seed picks the starting frame among the first loop's exit points).
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from platform.layouts import MOTION_FRAME
from platform.motion import clip as clip_format
from platform.motion.clip import Clip, derive, reference_frames
from platform.motion.folder import MotionLibrary
from platform.motion.gaits import smoothstep
from platform.motion.rotations import quat_from_euler, quat_multiply, quat_to_euler, yaw_of

FRAME_DIM = MOTION_FRAME.dim  # one pose frame: platform/layouts.py MOTION_FRAME
#: the fields of a pose frame (base_pos, base_quat, joint_pos) as slices
POS, QUAT, JOINTS = (MOTION_FRAME[name] for name in ("base_pos", "base_quat", "joint_pos"))
Z = POS.start + 2  # the trunk height's index in a frame
STAND = "stand"
_EXIT_TOL = 1e-6


class CommandError(ValueError):
    """An unknown command or a malformed script: the message lists what is allowed."""


# --- planar rigid motions (x, y, yaw) ---------------------------------------------------------------


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a o b for planar poses (x, y, yaw)."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def _inverse(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]])


@dataclasses.dataclass(frozen=True)
class _ClipInfo:
    """What the machine needs of one clip, computed once at construction."""

    name: str
    kind: str  # "state", "transition", "skill"
    label: str  # state name, "A->B", skill name
    target: str  # state the clip ends in
    frames: np.ndarray  # (T, 19) clip frames
    planar: np.ndarray  # (T, 3) x, y, yaw of each frame
    exits: frozenset[int]  # loop frames (>= 1) where a transition may start; T = the wrap
    end_step: np.ndarray  # planar step from the last frame to its virtual successor


def _clip_info(clip: Clip, kind: str, label: str, target: str) -> _ClipInfo:
    frames = MOTION_FRAME.pack({"base_pos": clip.base_pos, "base_quat": clip.base_quat, "joint_pos": clip.joint_pos}, np.float64)
    planar = np.concatenate([clip.base_pos[:, :2], np.unwrap(yaw_of(clip.base_quat))[:, None]], axis=1)
    steps = [_compose(_inverse(planar[-2]), planar[-1])]
    if clip.loop:  # average with the first step: exact for steady loops, second-order otherwise
        steps.append(_compose(_inverse(planar[0]), planar[1]))
    exits: set[int] = set()
    if clip.loop:
        same = np.abs(clip.joint_pos - clip.joint_pos[0]).max(axis=1) < _EXIT_TOL
        same &= np.abs(clip.base_pos[:, 2] - clip.base_pos[0, 2]) < _EXIT_TOL
        exits = {int(i) for i in np.flatnonzero(same) if i > 0} | {clip.num_frames}
    return _ClipInfo(clip.name, kind, label, target, frames, planar, frozenset(exits), np.mean(steps, axis=0))


def _place(frames: np.ndarray, placement: np.ndarray) -> np.ndarray:
    """Clip frames (n, 19) moved by the planar motion ``placement`` (x, y, yaw)."""
    out = frames.copy()
    c, s = np.cos(placement[2]), np.sin(placement[2])
    x, y = frames[:, POS.start], frames[:, POS.start + 1]
    out[:, POS.start] = placement[0] + c * x - s * y
    out[:, POS.start + 1] = placement[1] + s * x + c * y
    qz = np.array([[np.cos(placement[2] / 2), 0.0, 0.0, np.sin(placement[2] / 2)]])
    out[:, QUAT] = quat_multiply(qz, frames[:, QUAT])  # (1, 4) broadcast over the frames
    return out


def _loop_entry(info: _ClipInfo, prev: _ClipInfo, at: np.ndarray) -> tuple[int, np.ndarray]:
    """Entry frame of loop ``info`` after clip ``prev`` (best continuation of its last two
    frames' joints and joint steps) and the placement putting that frame at planar pose ``at``."""
    q, dq = prev.frames[-1, JOINTS], prev.frames[-1, JOINTS] - prev.frames[-2, JOINTS]
    loop_q = info.frames[:, JOINTS]
    before = np.roll(loop_q, 1, axis=0)  # frame j - 1 (wrapping)
    cost = np.abs(before - q).sum(1) + np.abs(before - np.roll(loop_q, 2, axis=0) - dq).sum(1)
    j = int(np.argmin(cost))
    return j, _compose(at, _inverse(info.planar[j]))


def continued_clip(clip: Clip, loop: Clip, frames: int) -> Clip:
    """``clip`` followed by ``frames`` frames of the looping clip ``loop``, placed as the state machine
    places a loop after a clip: its entry frame by the best continuation of the clip's last joints, then
    wrap after wrap, each placed by the loop's end step (so a transition A->B runs on into B's loop as
    the machine would play it). No blend at the join (the generator's transitions end exactly in their
    loop's pose; a captured one may not). The result does not loop and keeps reference state
    initialization on the original frames (``start_frames``): what ``bench learn`` evaluates 10-second
    episodes on, where a transition alone lasts 2-4 s.
    """
    if not loop.loop:
        raise ValueError(f"continued_clip: {loop.name!r} does not loop")
    if abs(clip.fps - loop.fps) > 1e-9:
        raise ValueError(f"continued_clip: {clip.name!r} at {clip.fps} fps, {loop.name!r} at {loop.fps} fps")
    head = _clip_info(clip, "transition", clip.name, loop.name)
    info = _clip_info(loop, "state", loop.name, loop.name)
    j, placement = _loop_entry(info, head, _compose(head.planar[-1], head.end_step))
    parts, left, n = [], int(frames), len(info.frames)
    while left > 0:
        take = min(left, n - j)
        parts.append(_place(info.frames[j : j + take], placement))
        left -= take
        if j + take == n:  # the wrap: the frame after the last sits one end step on
            placement = _compose(_compose(_compose(placement, info.planar[-1]), info.end_step), _inverse(info.planar[0]))
            j = 0
    tail = np.concatenate(parts, axis=0) if parts else np.zeros((0, FRAME_DIM))
    return Clip(clip.name, clip.source, clip.fps, False,
                np.concatenate([clip.base_pos, tail[:, POS]]), np.concatenate([clip.base_quat, tail[:, QUAT]]),
                np.concatenate([clip.joint_pos, tail[:, JOINTS]]), clip.skill, start_frames=clip.start_span)


def continued_transitions(clips: list[Clip], frames: int) -> list[Clip]:
    """``clips`` with every clip that ends in a state whose loop is among them continued into that loop
    for ``frames`` frames (:func:`continued_clip`): a transition "A->B" into B's loop, a kick or a
    jump into the stand. Looping clips and clips whose end state is absent are returned as they are."""
    loops = {c.name: c for c in clips if c.loop}
    out = []
    for c in clips:
        target = c.name.split("->", 1)[1] if "->" in c.name else (STAND if c.skill in ("kick", "jump") else None)
        out.append(continued_clip(c, loops[target], frames) if not c.loop and target in loops else c)
    return out


@dataclasses.dataclass(frozen=True)
class _Cursor:
    """Where playback stands: the next frame to emit is frame ``frame`` of clip ``clip`` placed by ``placement``."""

    clip: str
    frame: int
    placement: np.ndarray
    target: str  # the command in force
    skill_done: bool = False  # set when a skill has been played and the machine is back in stand
    offset: np.ndarray | None = None  # (15,) join mismatch being blended out: joints, height, roll, pitch
    since_switch: int = 0  # frames emitted since the offset was set


def _features(frame: np.ndarray) -> np.ndarray:
    """What a join blends (15,): joint positions (12), trunk height, roll, pitch (rad); x, y, yaw are placed."""
    roll_pitch = quat_to_euler(frame[QUAT])[:2]
    return np.concatenate([frame[JOINTS], frame[Z : Z + 1], roll_pitch])


def _apply_offset(frame: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """A frame (19,) with a feature offset (15,) added (joints, height, roll, pitch; yaw kept)."""
    out = frame.copy()
    out[JOINTS] += offset[:12]
    out[Z] += offset[12]
    roll, pitch, yaw = quat_to_euler(frame[QUAT])
    out[QUAT] = quat_from_euler(roll + offset[13], pitch + offset[14], yaw)
    return out


class StateMachine:
    """Plays the library's clips according to commands; see the module docstring.

    step() -> (19,) the frame of this step (and advances); window(n) -> (n, 19) x_ref of frames
    t+1 .. t+n; command(name) at any time; label() -> the clip, state and command of the last frame.
    """

    def __init__(self, library: MotionLibrary, seed: int = 0, start: str = STAND, blend_s: float = 0.2) -> None:
        self.library = library
        self.blend_frames = max(1, int(round(blend_s * float(library.graph.get("fps", 100.0)))))
        self.fps = float(library.graph.get("fps", 100.0))
        self._infos = self._index(library)
        self._next_hop = self._shortest_paths(library)
        if start not in library.states:
            raise CommandError(f"state machine: start state {start!r} is not in the library; allowed: {', '.join(library.states)}")
        info = self._infos[library.states[start]]
        exits = sorted(e for e in info.exits if e < len(info.frames)) or [0]
        first = int(np.random.default_rng(seed).choice([0] + exits))
        placement = _inverse(info.planar[first])
        self._cursor = _Cursor(info.name, first, placement, start)
        self._ahead: collections.deque[tuple[np.ndarray, _Cursor, str]] = collections.deque()
        #: x_ref rows (k, 19) of the first k frames of _ahead, each from its two neighbours (window's cache)
        self._x_ahead = np.zeros((0, clip_format.X_REF_DIM))
        self._last: tuple[np.ndarray, _Cursor, str] | None = None

    # --- graph ---
    @staticmethod
    def _index(library: MotionLibrary) -> dict[str, _ClipInfo]:
        infos = {}
        for state, name in library.states.items():
            infos[name] = _clip_info(library.clips[name], "state", state, state)
        for (a, b), name in library.transitions.items():
            infos[name] = _clip_info(library.clips[name], "transition", f"{a}->{b}", b)
        for skill, name in library.skills.items():
            infos[name] = _clip_info(library.clips[name], "skill", skill, STAND)
        return infos

    @staticmethod
    def _shortest_paths(library: MotionLibrary) -> dict[tuple[str, str], str]:
        """(from, to) -> first transition clip on a shortest route (breadth-first over transitions)."""
        out: dict[tuple[str, str], str] = {}
        graph: dict[str, list[tuple[str, str]]] = collections.defaultdict(list)
        for (a, b), name in sorted(library.transitions.items()):
            graph[a].append((b, name))
        for src in library.states:
            seen, queue = {src}, collections.deque((b, name) for b, name in graph[src])
            for b, name in graph[src]:
                seen.add(b)
                out[(src, b)] = name
            while queue:
                node, first = queue.popleft()
                for nxt, _ in graph[node]:
                    if nxt not in seen:
                        seen.add(nxt)
                        out[(src, nxt)] = first
                        queue.append((nxt, first))
        return out

    @property
    def commands(self) -> list[str]:
        """Everything ``command`` accepts: the states and the skills."""
        return list(self.library.states) + list(self.library.skills)

    # --- commands ---
    def command(self, target: str) -> None:
        """Command a state or a skill from now on; the look-ahead is re-planned."""
        if target not in self.library.states and target not in self.library.skills:
            raise CommandError(f"state machine: unknown command {target!r}; allowed: {', '.join(self.commands)}")
        self._ahead.clear()
        self._x_ahead = self._x_ahead[:0]
        self._cursor = dataclasses.replace(self._cursor, target=target, skill_done=False)

    # --- playback ---
    def _next_clip(self, state: str, target: str) -> tuple[str, str]:
        """The clip to play after loop ``state`` for command ``target``, and the command after it."""
        if target == state:
            return self.library.states[state], target
        if target in self.library.skills:
            if state == STAND:
                return self.library.skills[target], target
            goal = STAND
        else:
            goal = target
        hop = self._next_hop.get((state, goal))
        if hop is None:  # unreachable in this library: stay
            return self.library.states[state], target
        return hop, target

    def _enter_loop(self, info: _ClipInfo, prev: _ClipInfo, at: np.ndarray) -> tuple[int, np.ndarray]:
        return _loop_entry(info, prev, at)

    def _residual(self, cur: _Cursor) -> np.ndarray:
        """The part of the current blend offset still to be applied at the next frame."""
        if cur.offset is None:
            return np.zeros(15)
        return cur.offset * (1.0 - smoothstep(np.array(cur.since_switch / self.blend_frames)))

    def _joined(self, new: _Cursor, reference: np.ndarray, entry: np.ndarray, old: _Cursor) -> _Cursor:
        """``new`` with the blend offset that makes its entry continue ``reference`` (the frame that
        should have come, or the last one emitted, against ``entry``, its counterpart in the new clip)."""
        offset = _features(reference) - _features(entry) + self._residual(old)
        if np.abs(offset).max() < 1e-9:
            return new
        return dataclasses.replace(new, offset=offset, since_switch=0)

    def _switch(self, cur: _Cursor, info: _ClipInfo) -> _Cursor:
        """Cursor after clip ``info`` reached an exit (a loop exit point or a clip's end)."""
        if info.kind == "state":
            return self._leave_loop(cur, info)
        loop = self._infos[self.library.states[info.target]]
        world = _compose(cur.placement, info.planar[-1])
        j, placement = self._enter_loop(loop, info, _compose(world, info.end_step))
        new = _Cursor(loop.name, j, placement, cur.target, skill_done=cur.skill_done or info.kind == "skill")
        last = _place(info.frames[-1:], cur.placement)[0]
        return self._joined(new, last, _place(loop.frames[j - 1 : j] if j else loop.frames[-1:], placement)[0], cur)

    def _leave_loop(self, cur: _Cursor, info: _ClipInfo) -> _Cursor:
        """At a loop's exit point or wrap: continue the loop, or start the clip the command asks for."""
        world = lambda k: _compose(cur.placement, info.planar[k])  # noqa: E731
        at = _compose(world(len(info.frames) - 1), info.end_step) if cur.frame == len(info.frames) else world(cur.frame)
        start = 0 if cur.frame == len(info.frames) else cur.frame
        name, target = self._next_clip(info.label, cur.target)
        nxt = self._infos[name]
        if nxt.name == info.name:  # continue the loop
            return dataclasses.replace(cur, frame=start, placement=_compose(at, _inverse(info.planar[start])))
        # a skill, once begun, is done: the command falls back to stand
        target = STAND if nxt.kind == "skill" else target
        new = _Cursor(nxt.name, 0, _compose(at, _inverse(nxt.planar[0])), target)
        would_be = _place(info.frames[start : start + 1], _compose(at, _inverse(info.planar[start])))[0]
        return self._joined(new, would_be, _place(nxt.frames[:1], new.placement)[0], cur)

    def _advance(self, cur: _Cursor) -> tuple[np.ndarray, _Cursor, str]:
        """Emit one frame from ``cur``; returns the frame (19,), the next cursor and the clip name."""
        info = self._infos[cur.clip]
        at_exit = cur.frame == len(info.frames) or (
            info.kind == "state" and cur.frame in info.exits and cur.target != info.label
        )
        if at_exit:
            cur = self._switch(cur, info)
            info = self._infos[cur.clip]
        frame = _place(info.frames[cur.frame : cur.frame + 1], cur.placement)[0]
        if cur.offset is not None:
            if cur.since_switch >= self.blend_frames:
                cur = dataclasses.replace(cur, offset=None)
            else:
                frame = _apply_offset(frame, self._residual(cur))
        nxt = dataclasses.replace(cur, frame=cur.frame + 1, since_switch=cur.since_switch + 1)
        return frame, nxt, info.name

    def _fill(self, n: int) -> None:
        cur = self._ahead[-1][1] if self._ahead else self._cursor
        while len(self._ahead) < n:
            frame, cur, name = self._advance(cur)
            self._ahead.append((frame, cur, name))

    def step(self) -> np.ndarray:
        """The frame (19,) of this step: base_pos (3), base_quat (4), joint_pos (12); advances one step."""
        self._fill(1)
        self._last = self._ahead.popleft()
        self._x_ahead = self._x_ahead[1:]
        self._cursor = self._last[1]
        return self._last[0]

    def frames_ahead(self, n: int) -> np.ndarray:
        """The next n frames (n, 19) the machine will emit if no new command arrives."""
        self._fill(n)
        return np.stack([f for f, _, _ in list(self._ahead)[:n]])

    def window(self, n: int) -> np.ndarray:
        """x_ref (n, 19) of frames t+1 .. t+n (t = the last step), by the clip format's finite differences
        (platform.motion.clip.reference_frames) on the frames around them: each row from its frame's two
        neighbours, so rows are kept from step to step and only the frame entering the window is derived
        (all n after a command re-plans the look-ahead)."""
        self._fill(n + 1)
        if self._last is None:  # before the first step frame t+1 starts the sequence: one-sided differences
            frames = self.frames_ahead(n + 1)
            return reference_frames(frames[:, POS], frames[:, QUAT], frames[:, JOINTS], self.fps)[0][:n]
        have = len(self._x_ahead)
        if have < n:
            ahead = [f for f, _, _ in itertools.islice(self._ahead, max(have - 1, 0), n + 1)]
            block = np.stack(([self._last[0]] if have == 0 else []) + ahead)
            rows = reference_frames(block[:, POS], block[:, QUAT], block[:, JOINTS], self.fps)[0][1:-1]
            self._x_ahead = np.concatenate([self._x_ahead, rows])
        return self._x_ahead[:n].copy()

    @property
    def last_frame(self) -> np.ndarray:
        """The frame (19,) the last :meth:`step` emitted."""
        if self._last is None:
            raise RuntimeError("state machine: last_frame before the first step()")
        return self._last[0]

    def label(self) -> dict[str, Any]:
        """The last emitted frame's clip, its kind/label (state, "A->B" or skill) and the command in force."""
        if self._last is None:
            raise RuntimeError("state machine: label() before the first step()")
        info = self._infos[self._last[2]]
        return {"clip": info.name, "kind": info.kind, "label": info.label, "command": self._last[1].target}

    @property
    def skill_done(self) -> bool:
        """True once a commanded skill has been played and the machine is back in its stand loop."""
        return self._cursor.skill_done and self._infos[self._cursor.clip].kind == "state"


def _frames_clip(frames: np.ndarray, fps: float, name: str = "synth", source: str = "synthetic") -> Clip:
    quat = frames[:, QUAT] / np.linalg.norm(frames[:, QUAT], axis=1, keepdims=True)
    return Clip(name, source, fps, False, frames[:, POS], quat, frames[:, JOINTS])


# --- scripts and synthesis ----------------------------------------------------------------------------


def parse_script(script: str, allowed_states: list[str], allowed_skills: list[str]) -> list[tuple[str, float | None]]:
    """'stand:2,slow:3,kick' -> [("stand", 2.0), ("slow", 3.0), ("kick", None)] (a skill runs once, no time)."""
    items: list[tuple[str, float | None]] = []
    for raw in (part.strip() for part in script.split(",")):
        if not raw:
            continue
        name, _, secs = raw.partition(":")
        if name in allowed_skills and not secs:
            items.append((name, None))
            continue
        if name not in allowed_states:
            raise CommandError(
                f"command script: unknown command {name!r} in {raw!r}; allowed: states {', '.join(allowed_states)} "
                f"(as STATE:SECONDS) and skills {', '.join(allowed_skills)}"
            )
        try:
            seconds = float(secs)
        except ValueError:
            raise CommandError(f"command script: {raw!r} needs STATE:SECONDS with a number of seconds") from None
        if not (math.isfinite(seconds) and seconds > 0):
            raise CommandError(f"command script: {raw!r}: seconds must be a finite number > 0, got {secs}")
        items.append((name, seconds))
    if not items:
        raise CommandError("command script: empty; e.g. 'stand:2,slow:3,fast:4,fast-left:3,stand:2,kick,jump'")
    return items


@dataclasses.dataclass(frozen=True)
class Reference(Clip):
    """A synthesized reference: a Clip plus per-frame labels (saved as extra npz arrays).

"labels: "clip" (T,) clip name, "label" (T,) state / "A->B" / skill, "command" (T,) the command
    in force, "source" (T,) the clip's source, "command_velocity" (T, 3) forward m/s, lateral m/s, yaw rate rad/s of the commanded
    state's loop (0 for skills).
    """

    labels: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


def _state_velocity(library: MotionLibrary) -> dict[str, np.ndarray]:
    vel = {s: derive(library.clips[name]).x_ref[:, 0:3].mean(axis=0) for s, name in library.states.items()}
    return vel | {k: np.zeros(3) for k in library.skills}


def synthesize(library: MotionLibrary, script: str, seed: int = 0, max_seconds: float = 600.0) -> Reference:
    """Run the state machine on a command script; a Reference clip (source "synthetic", loop False).

    A STATE:SECONDS item holds its command for that long from the moment it is issued; a skill
    item is issued and held until the skill has played and the machine is back in stand.
    """
    sm = StateMachine(library, seed=seed)
    items = parse_script(script, list(library.states), list(library.skills))
    held = sum(seconds for _, seconds in items if seconds is not None)
    if held > max_seconds:
        raise CommandError(f"command script: holds its states for {held:g} s; allowed: at most max_seconds={max_seconds:g} s")
    frames: list[np.ndarray] = []
    labels: dict[str, list[Any]] = {"clip": [], "label": [], "command": [], "source": []}
    limit = int(max_seconds * sm.fps)

    def one_step() -> None:
        frames.append(sm.step())
        lab = sm.label() | {"source": library.clips[sm.label()["clip"]].source}
        for key in labels:
            labels[key].append(lab[key])
        if len(frames) > limit:
            raise CommandError(f"command script: longer than max_seconds={max_seconds} s (is a skill unreachable?)")

    for name, seconds in items:
        sm.command(name)
        if seconds is not None:
            for _ in range(int(round(seconds * sm.fps))):
                one_step()
        else:
            one_step()
            while not sm.skill_done:
                one_step()
    if len(frames) < 2:
        raise CommandError(
            f"command script {script!r}: lasts {len(frames)} frame(s) at {sm.fps:g} Hz; a reference needs at least 2 "
            f"({2 / sm.fps:g} s)"
        )
    arr = np.stack(frames)
    vel = _state_velocity(library)
    base = _frames_clip(arr, sm.fps)
    out = {k: np.array(v) for k, v in labels.items()}
    out["command_velocity"] = np.stack([vel[c] for c in labels["command"]])
    return Reference(**{f.name: getattr(base, f.name) for f in dataclasses.fields(Clip)}, labels=out)


def lead_in_clip(library: MotionLibrary, skill: str, lead_in_s: float, tail_s: float = 1.0, seed: int = 0) -> Clip:
    """Skill ``skill`` as the state machine plays it from stand, 'stand:LEAD,SKILL,stand:TAIL', as a training
    clip: named, sourced and labelled as the skill's own clip, with reference state initialization on the
    stand lead-in and on the skill clip's own start frames. An episode started in the lead-in stands for 0 to
    ``lead_in_s`` seconds before the skill begins, as an evaluation from stand does (``conf/scenario``);
    one started in the skill runs on through its return and ``tail_s`` of stand."""
    if lead_in_s <= 0 or tail_s <= 0:
        raise ValueError(f"lead_in_clip: lead_in_s and tail_s must be > 0, got {lead_in_s}, {tail_s}")
    name = library.skills.get(skill)
    if name is None:
        raise ValueError(f"lead_in_clip: {skill!r} is no skill of the library; it has {sorted(library.skills)}")
    own = library.clips[name]
    ref = synthesize(library, f"{STAND}:{lead_in_s},{skill},{STAND}:{tail_s}", seed=seed)
    first = int(np.flatnonzero(ref.labels["clip"] == name)[0])  # the skill's first frame, after the lead-in
    span = int(round(own.start_span * ref.fps / own.fps))
    return Clip(name, own.source, ref.fps, False, ref.base_pos, ref.base_quat, ref.joint_pos, own.skill,
                start_frames=first + span)


def save_reference(ref: Reference, path: Path) -> Path:
    """Write the reference whole: the clip fields plus its labels as ``label_<name>`` arrays
    (clip.load reads it as a plain Clip; :func:`load_labels` reads the labels)."""
    return clip_format.save(ref, path, extra={f"label_{k}": v for k, v in ref.labels.items()})


def load_labels(path: Path) -> dict[str, np.ndarray]:
    """The label arrays of a saved reference (keys without the ``label_`` prefix)."""
    with np.load(path, allow_pickle=False) as data:
        return {k[len("label_") :]: data[k] for k in data.files if k.startswith("label_")}


def reference_summary(ref: Reference) -> dict[str, Any]:
    """One JSON-able line about a reference: duration, the clips in playing order, continuity."""
    order = [str(c) for i, c in enumerate(ref.labels["clip"]) if i == 0 or c != ref.labels["clip"][i - 1]]
    dq = np.abs(np.diff(ref.joint_pos, axis=0)).max()
    dp = np.linalg.norm(np.diff(ref.base_pos, axis=0), axis=1).max()
    return {
        "frames": ref.num_frames,
        "duration_s": ref.duration,
        "clips": order,
        "max_joint_step_rad": float(dq),
        "max_base_step_m": float(dp),
        "sources": sorted({str(s) for s in ref.labels["source"]}),
    }
