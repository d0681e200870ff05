"""synth: synthetic Tsai-like scenes with exact ground truth, to validate calib.

This issue's part holds scene generation (cameras, poses, targets, exact
projections); rendering and the studies come with later issues.
"""

from .scenes import CAMERAS, Scene, look_at, make_scene, random_rotation, tsai_target

__all__ = ["CAMERAS", "Scene", "look_at", "make_scene", "random_rotation", "tsai_target"]
