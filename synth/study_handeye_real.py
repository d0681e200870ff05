"""Deprecated: the ``handeye-real`` study is :mod:`synth.studies.handeye_real`. Its public names
still resolve here, with a DeprecationWarning, for one release."""

from __future__ import annotations

import synth.studies.handeye_real
from synth.studies import moved_attribute


def __getattr__(name: str):
    return moved_attribute(__name__, (synth.studies.handeye_real,), name)
