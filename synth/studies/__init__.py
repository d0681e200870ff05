"""The studies of ``python -m synth.study``, one module per study.

Each module (``ellipse-bias`` is :mod:`synth.studies.ellipse_bias`) has ``NAME`` (the study's
subcommand), a docstring that is its ``--help`` (the first line is the one-line summary),
``add_parser(sub)`` and ``run(args) -> int`` (the exit code), and the study's functions, which
return the numbers as a dict (the JSON) and format them as a table. ``_common`` holds what
they share. ``synth.study`` is the dispatcher.
"""

from __future__ import annotations

import types
import warnings


def moved_attribute(old_module: str, modules: tuple, name: str):
    """The value of ``name`` defined in one of ``modules``, for the module-level ``__getattr__``
    of ``old_module``, where it used to be (a deprecated alias: warns DeprecationWarning)."""
    if not name.startswith("_") and name not in ("NAME", "add_parser", "run"):
        for module in modules:
            if name not in vars(module) or isinstance(vars(module)[name], types.ModuleType):
                continue
            value = vars(module)[name]
            if getattr(value, "__module__", module.__name__) != module.__name__:  # imported there, not defined
                continue
            warnings.warn(f"{old_module}.{name} is deprecated, use {module.__name__}.{name}", DeprecationWarning,
                          stacklevel=3)
            return value
    raise AttributeError(f"module {old_module!r} has no attribute {name!r}")
