"""The camera: Tsai's pinhole model with frame-buffer scaling and radial distortion, or the
OpenCV model (:mod:`.intrinsics`), and the camera files that hold it (``model: tsai``,
``model: opencv``, OpenCV FileStorage; :mod:`.files`); the projection as a function of a
parameter vector with its analytic Jacobian, which every refinement fits (:mod:`.projection`),
and a view's points and their reprojection residuals (:mod:`.points`)."""

from .files import KAPPA1_CORNER_RANGE, PLAUSIBLE, camera_from_dict, camera_image_size, load_camera
from .intrinsics import Camera, tsai_distortion_factor

__all__ = ["Camera", "camera_from_dict", "camera_image_size", "load_camera",
           "tsai_distortion_factor", "PLAUSIBLE", "KAPPA1_CORNER_RANGE"]
