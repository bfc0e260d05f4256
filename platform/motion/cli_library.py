"""`python -m platform.motion build|synth ...`: build the motion library, run the state machine.

    python -m platform.motion build [--mocap-dir DIR] [--config YAML] --out LIB
    python -m platform.motion synth LIB --commands "stand:2,slow:3,kick" [--seed 0] --out REF.npz

`build` prints the coverage report, its last line one JSON object (states, transitions,
transitions_from_data, skills, clips, ...). `synth` writes the synthesized reference clip (with
per-frame labels) and prints one JSON object describing it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from omegaconf import OmegaConf

from platform.cli import OneLineArgumentParser, bad_input_as_one_line
from platform.motion import library
from platform.motion.config_files import read_yaml_mapping


def _build(args: argparse.Namespace) -> None:
    cfg = OmegaConf.create(read_yaml_mapping(args.config, "motion config", library.LibraryError)) if args.config else None
    report = library.build_library(Path(args.out), cfg, mocap_dir=args.mocap_dir, progress=not args.quiet)
    print(f"library {args.out}: {report['states']} states, {report['transitions']} transitions, skills {', '.join(report['skills']) or 'none'}")
    print(f"  from data: {report['states_from_data']} states, {report['transitions_from_data']} transitions")
    filled = report["filled_from_generator"]
    print(f"  filled from the gait generator: {len(filled['states'])} states, {filled['transitions']} transitions")
    print(json.dumps(report))


def _synth(args: argparse.Namespace) -> None:
    from platform.motion import state_machine

    lib = library.load_library(Path(args.library))
    ref = state_machine.synthesize(lib, args.commands, seed=args.seed)
    path = state_machine.save_reference(ref, Path(args.out))
    print(json.dumps(state_machine.reference_summary(ref) | {"out": str(path)}))


def _parser() -> argparse.ArgumentParser:
    parser = OneLineArgumentParser(prog="python -m platform.motion")
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="build the motion library (synthetic gaits + kick + jump; --mocap-dir adds capture)")
    build.add_argument("--out", required=True, help="library folder to write (replaced whole)")
    build.add_argument("--mocap-dir", type=Path, default=None, help="folder of *_joint_pos.txt dog captures")
    build.add_argument("--config", type=Path, default=None, help="motion config YAML (default conf/motion/default.yaml)")
    build.add_argument("--quiet", action="store_true", help="no progress bars")
    build.set_defaults(run=_build)
    synth = sub.add_parser("synth", help="run the animation state machine on a command script")
    synth.add_argument("library", help="library folder (from `build`)")
    synth.add_argument("--commands", required=True, help="e.g. stand:2,slow:3,fast:4,fast-left:3,stand:2,kick,jump")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--out", required=True, help="reference .npz to write")
    synth.set_defaults(run=_synth)
    return parser


def main(argv: list[str] | None = None) -> None:
    """argv starts with the subcommand name (build or synth)."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    with bad_input_as_one_line(f"python -m platform.motion {args.command}", (library.LibraryError, ValueError, OSError)):
        args.run(args)
