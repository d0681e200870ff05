"""Deprecated: ``calib.slit.core`` was split into :mod:`calib.slit.sensor`, ``corner``,
``pose2d``, ``pose3d``, ``path``, ``files`` and ``example``; import from :mod:`calib.slit`.

This module only re-exports :mod:`calib.slit`'s names, with a :class:`DeprecationWarning`,
and will be removed in the next release.
"""

import warnings

from . import *  # noqa: F403 -- the whole public API, as the old module had it
from . import __all__  # noqa: F401

warnings.warn("calib.slit.core is deprecated and will be removed in the next release: import from calib.slit",
              DeprecationWarning, stacklevel=2)
