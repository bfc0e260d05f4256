"""Go1 generic-motor-skills platform.

This package is named ``platform`` (the design card fixes the layout), which shadows Python's
standard ``platform`` module that torch, wandb and many others import. We therefore load the
standard module's own file and re-export every public name, so ``platform.system()`` keeps
working for everyone while ``python -m platform.train`` runs our entry points.
"""

import importlib.util as _ilu
import os as _os
import sysconfig as _sysconfig

_spec = _ilu.spec_from_file_location(
    "_stdlib_platform", _os.path.join(_sysconfig.get_paths()["stdlib"], "platform.py")
)
_stdlib_platform = _ilu.module_from_spec(_spec)
_spec.loader.exec_module(_stdlib_platform)
globals().update(
    {k: v for k, v in vars(_stdlib_platform).items() if not (k.startswith("__") and k.endswith("__"))}
)

__version__ = "0.1.0"
