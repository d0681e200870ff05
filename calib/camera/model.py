"""The names of the former single camera module, kept for code that imports
``calib.camera.model``: the model is :mod:`calib.camera.intrinsics`, the camera files
:mod:`calib.camera.files`. New code imports from :mod:`calib.camera`."""

from .files import KAPPA1_CORNER_RANGE, PLAUSIBLE, camera_from_dict, load_camera
from .intrinsics import Camera, tsai_distortion_factor

__all__ = ["Camera", "tsai_distortion_factor", "load_camera", "camera_from_dict", "PLAUSIBLE", "KAPPA1_CORNER_RANGE"]
