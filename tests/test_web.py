"""The web page drives the controller: headless Chromium opens it, clicks a command, sees it take effect.

Debian's Chromium (``make test`` installs it) runs under Playwright with the flags a closed network
needs; a missing browser or driver fails the test with what to install, it never skips.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from envs.go1.robot import load_model
from platform.deploy.controller import Controller
from platform.deploy.spec import load_spec
from platform.deploy.web import WebViewer, capsule_mesh, command_rows, cylinder_mesh
from platform.play import make_robot
from tests.conftest import REPO

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
PAGE_TIMEOUT_MS = 30_000  # software WebGL on 2 busy cores: the first page load takes 5-15 s


@pytest.fixture
def page(tmp_path: Path) -> Iterator[object]:
    """A Playwright page in a fresh headless Chromium profile (no browser download: Debian's binary)."""
    if not CHROMIUM.is_file():
        pytest.fail(f"{CHROMIUM} not found: `apt-get install -y chromium` (make test does it)", pytrace=False)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("playwright is not installed: `pip install -e '.[dev]'` (make test does it)", pytrace=False)
    with sync_playwright() as driver:
        browser = driver.chromium.launch_persistent_context(
            tmp_path / "profile", executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS,
            viewport={"width": 960, "height": 600},
        )
        try:
            yield browser.new_page()
        finally:
            browser.close()


def _run_loop(controller: Controller, viewer: WebViewer, stop: threading.Event, seen: list[dict],
              errors: list[BaseException]) -> None:
    """The control loop as platform.play runs it, in real time: tick, record the status, update the page."""
    start, n, period = time.monotonic(), 0, 1.0 / controller.spec.control_hz
    try:
        while not stop.is_set():
            controller.step()
            status = controller.status()
            seen.append(status)
            viewer.update(controller.robot.data, status)
            n += 1
            time.sleep(max(0.0, start + n * period - time.monotonic()))
    except BaseException as error:  # noqa: BLE001 - surfaced by the test thread
        errors.append(error)


def _status_cell(page, key: str):
    """The page's status table cell that shows ``key``'s value."""
    row = page.get_by_role("row").filter(has=page.get_by_role("cell", name=key, exact=True))
    return row.get_by_role("cell").nth(1)


def test_page_drives_controller_in_chromium(page, tiny_policy_dir: Path, tmp_path: Path) -> None:
    """The real pipeline: the tiny policy's Controller at 100 Hz, its page in Chromium; a click on "kick"
    reaches the controller (its clip becomes the kick) and the page's status table shows it."""
    from playwright.sync_api import expect

    controller = Controller(tiny_policy_dir, make_robot(load_spec(tiny_policy_dir)))
    viewer = WebViewer(controller.robot.model, controller.commands, controller.command, port=0)
    stop, seen, errors = threading.Event(), [], []
    loop = threading.Thread(target=_run_loop, args=(controller, viewer, stop, seen, errors))
    loop.start()
    try:
        page.goto(viewer.url)
        for name in controller.commands:
            expect(page.get_by_role("button", name=name, exact=True)).to_be_attached(timeout=PAGE_TIMEOUT_MS)
        expect(_status_cell(page, "clip")).to_have_text("stand", timeout=PAGE_TIMEOUT_MS)
        clicked_at = len(seen)
        page.get_by_role("button", name="kick", exact=True).click()
        expect(_status_cell(page, "label")).to_have_text("kick", timeout=5_000)  # the kick plays for ~3.5 s
        expect(_status_cell(page, "clip")).to_have_text("kick")
        expect(_status_cell(page, "command")).to_have_text("kick")  # the command given (the goal falls back to stand)
        pitch_text = _status_cell(page, "pitch_deg").inner_text()
        page.screenshot(path=tmp_path / "web.png")
    finally:
        stop.set()
        loop.join()
        viewer.close()
    assert not errors, errors
    assert all(s["clip"] != "kick" for s in seen[:clicked_at])
    kick = [s for s in seen[clicked_at:] if s["clip"] == "kick"]
    assert kick and kick[0]["label"] == "kick", seen[clicked_at:][:3]
    assert np.isfinite([s["pitch_deg"] for s in seen]).all()
    assert np.isfinite(float(pitch_text)), pitch_text
    shot = iio.imread(tmp_path / "web.png")[:, :600, :3]  # the 3D view, left of the GUI panel
    dark = (shot.max(axis=-1) < 90).sum()  # the trunk (RGB 51, 51, 56 lit) and feet against a white floor
    # the robot seen from wherever the browser's camera is when the shot is taken (a follow camera still settling:
    # ~500 pixels from afar, thousands close up); an empty view has none
    assert dark > 300, f"robot not drawn? only {dark} dark pixels in {tmp_path / 'web.png'}"


def test_port_in_use_is_an_error_naming_it() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(OSError, match=f"port {port}"):
            WebViewer(load_model(None), ["stand"], print, port=port)


@pytest.mark.parametrize(
    ("shape", "volume"),
    [
        (capsule_mesh, np.pi * 0.02**2 * 0.2 + 4 / 3 * np.pi * 0.02**3),  # cylinder of 2 h + a sphere of r
        (cylinder_mesh, np.pi * 0.02**2 * 0.2),
    ],
)
def test_round_meshes_are_closed_outward_and_sized(shape, volume: float) -> None:
    """r = 0.02 m, h = 0.1 m: every edge borders two faces, and the signed volume (outward faces) is the solid's."""
    vertices, faces = shape(0.02, 0.1)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)
    v0, v1, v2 = (vertices[faces[:, i]].astype(np.float64) for i in range(3))
    signed = np.einsum("ij,ij->", v0, np.cross(v1, v2)) / 6.0
    np.testing.assert_allclose(signed, volume, rtol=0.03)  # 24-gon rings: 1.1 % short of the circle


def test_commands_sit_in_rows_by_family_with_the_skills_last() -> None:
    commands = ["stand", "stand-left", "slow", "slow-left", "slow-right", "fast", "kick", "jump", "flip", "roll"]
    assert command_rows(commands) == [
        ("stand", ["stand", "stand-left"]),
        ("slow", ["slow", "slow-left", "slow-right"]),
        ("", ["fast", "kick", "jump"]),
        ("", ["flip", "roll"]),
    ]


def test_web_imports_no_training_stack() -> None:
    code = (
        "import sys, platform.deploy.web; "
        "print(sorted(m for m in ('torch', 'torchrl', 'tensordict', 'hydra', 'omegaconf') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
