"""Deprecated module paths of calib 0.1, kept importable for one release.

calib 0.1 had one flat module per concept (``calib.refine``, ``calib.masks``, ...). They now
live in subpackages; importing an old path gives the new module's names with a
:class:`DeprecationWarning` that says where they went.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import sys
import warnings

MOVED = {
    "calib.lines": "calib.extrinsics.lines",
    "calib.solvers": "calib.extrinsics.linear",
    "calib.translation": "calib.extrinsics.translation",
    "calib.rls": "calib.extrinsics.rls",
    "calib.refine": "calib.extrinsics.refine",
    "calib.robust": "calib.extrinsics.robust",
    "calib.result": "calib.extrinsics.result",
    "calib.masks": "calib.targets.masks",
    "calib.detection": "calib.targets.detection",
    "calib.views": "calib.targets.views",
    "calib.overlay": "calib.pictures.overlay",
    "calib.outputs": "calib.cli._output",
    "calib.cli_slit": "calib.cli.slit",
}


class MovedModuleFinder:
    """Import hook: an old module path loads as a module holding the new module's names.

    A meta path finder and its loader by protocol (``find_spec``, ``create_module``,
    ``exec_module``): subclassing ``importlib.abc``'s classes would import
    ``importlib.resources`` and more at every start of calib (about 6-10 ms).
    """

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.machinery.ModuleSpec(fullname, self)
        return None

    def create_module(self, spec):
        return None  # the default: a new, empty module

    def exec_module(self, module):
        new = MOVED[module.__name__]
        warnings.warn(f"{module.__name__} is deprecated and will be removed in calib 0.3: import {new} "
                      "(or the subpackage) instead", DeprecationWarning, stacklevel=2)
        target = importlib.import_module(new)
        module.__dict__.update({k: v for k, v in vars(target).items() if not k.startswith("__")})
        module.__doc__ = target.__doc__


def install() -> None:
    """Put the finder on :data:`sys.meta_path` (once)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedModuleFinder())
