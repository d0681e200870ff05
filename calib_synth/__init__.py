"""calib_synth: synthetic Tsai-like scenes with exact ground truth, to validate calib.

Scene generation (cameras, poses, targets, exact projections) is here; rendering
(``calib_synth.render``), robot cells (``calib_synth.cell``), slit scenes (``calib_synth.slit``) and the
studies (``python -m calib_synth.study``, one module each in ``calib_synth.studies``) are in their modules;
see docs/synth.md.
"""

from .scenes import CAMERAS, Scene, look_at, make_scene, random_rotation, tsai_target

__all__ = ["CAMERAS", "Scene", "look_at", "make_scene", "random_rotation", "tsai_target"]
