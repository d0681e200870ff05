"""Deprecated: the hand-eye studies are :mod:`synth.studies.handeye`, :mod:`synth.studies.cartesian`
and :mod:`synth.studies.handeye_sigma`. Their public names still resolve here, with a
DeprecationWarning, for one release."""

from __future__ import annotations

import synth.studies.cartesian
import synth.studies.handeye
import synth.studies.handeye_sigma
from synth.studies import moved_attribute


def __getattr__(name: str):
    return moved_attribute(__name__, (synth.studies.handeye, synth.studies.cartesian, synth.studies.handeye_sigma),
                           name)
