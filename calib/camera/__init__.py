"""The camera: Tsai's pinhole model with frame-buffer scaling and radial distortion, the
OpenCV model, and camera files (``model: tsai``, ``model: opencv``, OpenCV FileStorage)."""

from .model import Camera, camera_from_dict, load_camera

__all__ = ["Camera", "camera_from_dict", "load_camera"]
