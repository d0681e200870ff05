"""synth: synthetic Tsai-like scenes with exact ground truth, to validate calib.

Scene generation (cameras, poses, targets, exact projections) is here; rendering
(``synth.render``), robot cells (``synth.cell``), slit scenes (``synth.slit``) and the
studies (``python -m synth.study``, one module each in ``synth.studies``) are in their modules;
see docs/synth.md.
"""

from .scenes import CAMERAS, Scene, look_at, make_scene, random_rotation, tsai_target

__all__ = ["CAMERAS", "Scene", "look_at", "make_scene", "random_rotation", "tsai_target"]
