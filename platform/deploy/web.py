"""Drive the controller from a web page: viser draws the MuJoCo model live and serves a button per command.

``WebViewer(model, commands, on_command, port)`` starts a viser server (its own thread) on
``host:port``; a browser at ``viewer.url`` (over a forwarded port on a headless server) sees the
robot in 3D, one button per state machine command (a click calls ``on_command(name)`` from
viser's thread: the callee queues it) and a status table. The control loop calls
``update(data, status)`` after each step; the page follows at about 30 Hz of wall-clock time.

The scene mirrors mjlab's viser viewer: one frame node per moving body, posed from
``data.xpos`` / ``data.xquat``, with that body's geoms as children at their fixed
``geom_pos`` / ``geom_quat``; geoms of bodies welded to the world (the floor) are drawn once.
Visible geoms are those of the groups MuJoCo shows by default with a non-zero alpha; planes are
drawn as grids, boxes, spheres, ellipsoids and meshes as such, capsules and cylinders as meshes
of revolution about their z axis. Height fields and SDFs are not drawn.

Imports numpy, mujoco and viser only (the runtime stays free of torch and the training stack).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping

import mujoco
import numpy as np
import viser

SCENE_HZ = 30.0  # wall-clock rate of scene and status updates
FLOOR_EXTENT_M = 20.0  # an infinite plane (size 0) is drawn as a square grid this wide
CAMERA_OFFSET_M = (0.9, -1.2, 0.15)  # initial camera position from the point it looks at
LOOK_BELOW_M = 0.12  # the camera looks at this far below the followed body (the legs in view)
ROUND_SEGMENTS = 24  # points around a capsule or cylinder
SKY_LIGHT = ((255, 255, 255), (120, 120, 120), 2.5)  # hemisphere light: sky and ground RGB, intensity
ROW_BUTTONS = 3  # command buttons to a row for the commands alone in their family


def _revolve(radii: np.ndarray, heights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface of revolution about z through a profile (r_k, z_k), k = 0..K-1, from pole to pole.

    The first and last points are the poles (r = 0: one vertex each), the others rings of
    S = ``ROUND_SEGMENTS`` vertices. Returns vertices (2 + (K-2) S, 3) and faces (2 (K-2) S, 3),
    wound outward for a profile that runs from the bottom pole up.
    """
    angle = np.linspace(0.0, 2.0 * np.pi, ROUND_SEGMENTS, endpoint=False)
    ring = np.stack([np.cos(angle), np.sin(angle)], axis=1)  # (S, 2)
    rings = [np.column_stack([r * ring, np.full(ROUND_SEGMENTS, z)]) for r, z in zip(radii[1:-1], heights[1:-1])]
    vertices = np.concatenate([[[0.0, 0.0, heights[0]]], *rings, [[0.0, 0.0, heights[-1]]]])
    top, s = len(vertices) - 1, np.arange(ROUND_SEGMENTS)
    k, s_k = np.meshgrid(np.arange(len(rings) - 1), s, indexing="ij")
    a = 1 + k * ROUND_SEGMENTS + s_k
    b = 1 + k * ROUND_SEGMENTS + (s_k + 1) % ROUND_SEGMENTS
    c, d = a + ROUND_SEGMENTS, b + ROUND_SEGMENTS
    last = 1 + (len(rings) - 1) * ROUND_SEGMENTS
    faces = np.concatenate([
        np.stack([np.zeros_like(s), 1 + (s + 1) % ROUND_SEGMENTS, 1 + s], -1),  # bottom fan
        np.stack([a, b, d], -1).reshape(-1, 3),
        np.stack([a, d, c], -1).reshape(-1, 3),
        np.stack([np.full_like(s, top), last + s, last + (s + 1) % ROUND_SEGMENTS], -1),  # top fan
    ])
    return vertices.astype(np.float32), faces.astype(np.uint32)


def capsule_mesh(radius: float, half_length: float) -> tuple[np.ndarray, np.ndarray]:
    """A capsule along z: a cylinder of ``half_length`` (m) each side of the origin, hemispheres of ``radius`` (m)."""
    polar = np.linspace(-0.5 * np.pi, 0.5 * np.pi, ROUND_SEGMENTS // 2 + 1)
    lower, upper = polar[: len(polar) // 2 + 1], polar[len(polar) // 2 :]
    radii = radius * np.cos(np.concatenate([lower, upper]))
    heights = radius * np.sin(np.concatenate([lower, upper]))
    heights += np.where(np.arange(len(radii)) < len(lower), -half_length, half_length)
    return _revolve(radii, heights)


def cylinder_mesh(radius: float, half_length: float) -> tuple[np.ndarray, np.ndarray]:
    """A cylinder along z, ``half_length`` (m) each side of the origin; each rim is two rings for sharp edges."""
    radii = np.array([0.0, radius, radius, radius, radius, 0.0])
    heights = np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]) * half_length
    return _revolve(radii, heights)


def _geom_rgba(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """The geom's colour (4,) in [0, 1]: its material's where it has one, as MuJoCo's renderer does."""
    material = model.geom_matid[geom]
    return model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]


def visible_geoms(model: mujoco.MjModel) -> list[int]:
    """Geoms MuJoCo draws by default: a group enabled in a fresh ``MjvOption`` and a non-zero alpha."""
    shown = mujoco.MjvOption().geomgroup
    return [
        g
        for g in range(model.ngeom)
        if model.geom_group[g] < len(shown) and shown[model.geom_group[g]] and _geom_rgba(model, g)[3] > 0
    ]


@dataclasses.dataclass(frozen=True)
class _Look:
    """A geom's colour (RGB 0-255) and opacity (None: opaque)."""

    color: tuple[int, int, int]
    opacity: float | None

    @classmethod
    def of(cls, model: mujoco.MjModel, geom: int) -> _Look:
        rgba = _geom_rgba(model, geom)
        r, g, b = (int(c) for c in np.round(255 * rgba[:3]))
        color = (r, g, b)
        return cls(color, None if rgba[3] >= 1.0 else float(rgba[3]))


def _plane(scene: viser.SceneApi, name: str, size: np.ndarray, look: _Look, **pose: np.ndarray) -> None:
    """A plane as a grid of ``2 size[:2]`` m (``FLOOR_EXTENT_M`` square where MuJoCo's is infinite)."""
    width, height = (2 * size[:2]) if size[0] > 0 and size[1] > 0 else (FLOOR_EXTENT_M, FLOOR_EXTENT_M)
    scene.add_grid(
        name, width=float(width), height=float(height), cell_size=0.25, section_size=1.0,
        plane_color=look.color, plane_opacity=1.0 if look.opacity is None else look.opacity, **pose,
    )


def _box(scene: viser.SceneApi, name: str, size: np.ndarray, look: _Look, **pose: np.ndarray) -> None:
    """A box of half sizes ``size`` (3,) m."""
    scene.add_box(name, color=look.color, dimensions=2 * size, opacity=look.opacity, **pose)


def _sphere(scene: viser.SceneApi, name: str, size: np.ndarray, look: _Look, **pose: np.ndarray) -> None:
    """A sphere of radius ``size[0]`` m."""
    scene.add_icosphere(name, radius=float(size[0]), color=look.color, subdivisions=2, opacity=look.opacity, **pose)


def _ellipsoid(scene: viser.SceneApi, name: str, size: np.ndarray, look: _Look, **pose: np.ndarray) -> None:
    """An ellipsoid of semi-axes ``size`` (3,) m: a unit sphere scaled."""
    scale = (float(size[0]), float(size[1]), float(size[2]))
    scene.add_icosphere(name, radius=1.0, color=look.color, subdivisions=2, scale=scale, opacity=look.opacity, **pose)


def _capsule(scene: viser.SceneApi, name: str, size: np.ndarray, look: _Look, **pose: np.ndarray) -> None:
    """A capsule of radius ``size[0]`` and half length ``size[1]`` m along z."""
    vertices, faces = capsule_mesh(float(size[0]), float(size[1]))
    scene.add_mesh_simple(name, vertices, faces, color=look.color, opacity=look.opacity, **pose)


def _cylinder(scene: viser.SceneApi, name: str, size: np.ndarray, look: _Look, **pose: np.ndarray) -> None:
    """A cylinder of radius ``size[0]`` and half length ``size[1]`` m along z."""
    vertices, faces = cylinder_mesh(float(size[0]), float(size[1]))
    scene.add_mesh_simple(name, vertices, faces, color=look.color, opacity=look.opacity, **pose)


_SHAPES = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): _plane,
    int(mujoco.mjtGeom.mjGEOM_BOX): _box,
    int(mujoco.mjtGeom.mjGEOM_SPHERE): _sphere,
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): _ellipsoid,
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): _capsule,
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): _cylinder,
}


def _add_geom(
    scene: viser.SceneApi, model: mujoco.MjModel, geom: int, name: str, position: np.ndarray, wxyz: np.ndarray
) -> None:
    """Add one geom as a scene node at ``position`` (3,) m and ``wxyz`` (4,) in its parent's frame (none for an hfield or SDF)."""
    kind, look = int(model.geom_type[geom]), _Look.of(model, geom)
    if kind == int(mujoco.mjtGeom.mjGEOM_MESH):
        mesh = model.geom_dataid[geom]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        scene.add_mesh_simple(
            name, model.mesh_vert[v0 : v0 + nv], model.mesh_face[f0 : f0 + nf], color=look.color,
            opacity=look.opacity, flat_shading=True, position=position, wxyz=wxyz,
        )
    elif kind in _SHAPES:
        _SHAPES[kind](scene, name, model.geom_size[geom], look, position=position, wxyz=wxyz)


def _is_static(model: mujoco.MjModel, body: int) -> bool:
    """True for the world body and bodies welded to it (no mocap): their pose never changes."""
    return body == 0 or (model.body_weldid[body] == 0 and model.body_mocapid[body] < 0)


def _followed_body(model: mujoco.MjModel) -> int | None:
    """The body of the first free joint (the trunk of a floating-base robot), or None."""
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    return int(model.jnt_bodyid[free[0]]) if len(free) else None


def command_rows(commands: list[str]) -> list[tuple[str, list[str]]]:
    """(label, commands) rows of buttons: a family of commands named alike ("fast", "fast-left", ...) shares a
    row labelled with its first name, the commands alone in their family (the skills) follow, unlabelled,
    ``ROW_BUTTONS`` to a row."""
    families: dict[str, list[str]] = {}
    for name in commands:
        families.setdefault(name.split("-", 1)[0], []).append(name)
    rows = [(family, names) for family, names in families.items() if len(names) > 1]
    singles = [names[0] for names in families.values() if len(names) == 1]
    return rows + [("", singles[i : i + ROW_BUTTONS]) for i in range(0, len(singles), ROW_BUTTONS)]


def format_status(status: Mapping[str, object]) -> str:
    """The status as a two-column markdown table, one row per key in order; floats to 2 decimals."""
    rows = ["| | |", "|---|---|"]
    for key, value in status.items():
        text = f"{value:.2f}" if isinstance(value, float | np.floating) else str(value)
        rows.append(f"| {key} | {text.replace('|', '/')} |")
    return "\n".join(rows)


def _serve(host: str, port: int) -> viser.ViserServer:
    """Start viser on exactly ``host:port`` (0: any free port); a port in use is an OSError naming it."""
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if port and server.get_port() != port:  # viser moves on to the next free port by itself
        server.stop()
        raise OSError(f"web viewer: port {port} on {host} is already in use; pass another port")
    return server


class WebViewer:
    """A viser page that shows a MuJoCo model live, with one button per command and a status table.

    Args:
        model: the model to draw (its visible geoms, module docstring).
        commands: one button each; a click calls ``on_command(name)`` from viser's thread.
        port: the port to serve on, exactly (in use: OSError naming it); 0 for any free one.
        host: the address to listen on (127.0.0.1: reach it through a forwarded port).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        commands: list[str],
        on_command: Callable[[str], None],
        port: int = 8080,
        host: str = "127.0.0.1",
    ) -> None:
        self._host = host
        self._server = _serve(host, port)
        self._server.scene.set_up_direction("+z")
        # a hemisphere light instead of viser's environment map: as bright, and the first frame comes
        # seconds sooner in a software renderer (a browser without a GPU)
        self._server.scene.configure_environment_map(None)
        sky, ground, intensity = SKY_LIGHT
        self._server.scene.add_light_hemisphere("/light", sky_color=sky, ground_color=ground, intensity=intensity)
        self._last_update = -np.inf
        self._follow = _followed_body(model)
        self._follow_xy: np.ndarray | None = None
        self._bodies, self._frames = self._draw(model)
        self._add_controls(commands, on_command)

    def _draw(self, model: mujoco.MjModel) -> tuple[np.ndarray, list[viser.FrameHandle]]:
        """Draw every visible geom; returns the moving bodies (B,) and their frame nodes."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        scene = self._server.scene
        shown = visible_geoms(model)
        bodies, frames = [], []
        for body in sorted({int(model.geom_bodyid[g]) for g in shown}):
            geoms = [g for g in shown if model.geom_bodyid[g] == body]
            if _is_static(model, body):
                for g in geoms:
                    quat = np.empty(4)
                    mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
                    _add_geom(scene, model, g, f"/world/geom_{g}", data.geom_xpos[g], quat)
                continue
            name = f"/robot/{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f'body_{body}'}"
            frames.append(scene.add_frame(name, show_axes=False, position=data.xpos[body], wxyz=data.xquat[body]))
            bodies.append(body)
            for g in geoms:
                _add_geom(scene, model, g, f"{name}/geom_{g}", model.geom_pos[g], model.geom_quat[g])
        self._aim_camera(model, data)
        return np.array(bodies, dtype=int), frames

    def _aim_camera(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """A new page's camera: ``CAMERA_OFFSET_M`` from just below the followed body, the model's field of view."""
        target = data.xpos[self._follow or 0] - np.array([0.0, 0.0, LOOK_BELOW_M])
        self._server.initial_camera.position = target + np.array(CAMERA_OFFSET_M)
        self._server.initial_camera.look_at = target
        self._server.initial_camera.fov = np.deg2rad(model.vis.global_.fovy)

    def _add_controls(self, commands: list[str], on_command: Callable[[str], None]) -> None:
        """The status table, one button per command (in rows: :func:`command_rows`) and the follow switch."""
        gui = self._server.gui
        with gui.add_folder("Status"):
            self._status = gui.add_markdown(format_status({"time_s": 0.0}))
        with gui.add_folder("Commands"):
            for label, names in command_rows(commands):
                row = gui.add_button_group(label, names)
                row.on_click(lambda event: on_command(event.target.value))
        self._follow_box = gui.add_checkbox(
            "follow robot", initial_value=self._follow is not None, disabled=self._follow is None
        )

    def update(self, data: mujoco.MjData, status: Mapping[str, object]) -> None:
        """Show ``data``'s body poses and ``status`` (its keys as rows); at most ``SCENE_HZ`` times a second.

        Called by the control loop (one thread) after each step; a call within 1 / ``SCENE_HZ`` s of
        the last one that drew returns at once.
        """
        now = time.monotonic()
        if now - self._last_update < 1.0 / SCENE_HZ:
            return
        self._last_update = now
        with self._server.atomic():
            for frame, body in zip(self._frames, self._bodies):
                frame.position = data.xpos[body]
                frame.wxyz = data.xquat[body]
            self._status.content = format_status(status)
        self._follow_camera(data)

    def _follow_camera(self, data: mujoco.MjData) -> None:
        """Shift each client's camera by the followed body's horizontal motion since the last update."""
        if self._follow is None:
            return
        xy = data.xpos[self._follow, :2].copy()
        shift, self._follow_xy = (xy - self._follow_xy if self._follow_xy is not None else None), xy
        if shift is None or not self._follow_box.value or not np.any(shift):
            return
        delta = np.array([shift[0], shift[1], 0.0])
        for client in self._server.get_clients().values():
            client.camera.position = client.camera.position + delta  # viser moves look_at along

    @property
    def url(self) -> str:
        """The page's address, e.g. ``http://127.0.0.1:8080``."""
        return f"http://{self._host}:{self._server.get_port()}"

    def close(self) -> None:
        """Stop the server (the page then shows it as disconnected)."""
        self._server.stop()
