"""`python -m platform.motion <command> ...`: build, inspect, plot and render motion clips."""

from __future__ import annotations

import importlib
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering (videos) unless the user chose a backend; before mujoco loads

COMMANDS = {
    "retarget": "platform.motion.cli_inspect",  # mocap keypoints -> clip
    "stats": "platform.motion.cli_inspect",  # one JSON object of clip statistics
    "show": "platform.motion.cli_inspect",  # plots
    "render": "platform.motion.cli_inspect",  # MP4 of the kinematic replay
    "build": "platform.motion.cli_library",  # build the motion library
    "synth": "platform.motion.cli_library",  # run the animation state machine on a command script
}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in COMMANDS:
        sys.exit(f"usage: python -m platform.motion {{{','.join(COMMANDS)}}} ...  (got {argv[:1] or 'nothing'})")
    importlib.import_module(COMMANDS[argv[0]]).main(argv)


if __name__ == "__main__":
    main()
