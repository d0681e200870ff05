"""Deprecated: the hand-eye studies are :mod:`synth.studies.handeye`, :mod:`synth.studies.cartesian`
and :mod:`synth.studies.handeye_sigma`. Their public names still resolve here, with a
DeprecationWarning, for one release."""

from __future__ import annotations

from synth.studies import cartesian, handeye, handeye_sigma, moved_attribute


def __getattr__(name: str):
    return moved_attribute(__name__, (handeye, cartesian, handeye_sigma), name)
