"""Many-view camera calibration: the intrinsics (OpenCV's model, or Tsai's f, S_x, centre and κ1)
and every view's pose from many views of known points. The start (:mod:`.start`: Zhang's
closed-form method, or paper 2's linear method on a non-coplanar view), the parameter layout
and the projection of a view (:mod:`.model`), the joint Levenberg-Marquardt refinement with the
Schur complement and the front door :func:`calibrate_intrinsics` (:mod:`.solver`), the views' checks
(:mod:`.views`), the result (:mod:`.result`), the projection uncertainty (:mod:`.projection`), the pictures
(:mod:`.pictures`), the projection difference of two cameras (:mod:`.compare`) and the check of the lens
model by fits of disjoint groups of the views (:mod:`.crossval`, run by :func:`cross_validate`)."""

from .compare import ProjectionDiff, compare_camera_files, projection_diff
from .crossval import CrossValidation
from .model import DEFAULT_ESTIMATE, MODELS, OPENCV_TERMS, TSAI_TERMS, parameter_names
from .pictures import coverage_warning, view_reprojections, write_pictures
from .projection import projection_sigma_map, projection_sigma_px, projection_sigma_summary
from .result import IntrinsicsResult, ViewFit
from .solver import calibrate_intrinsics, cross_validate
from .start import homography, zhang_camera_matrix

__all__ = [
    "calibrate_intrinsics", "IntrinsicsResult", "ViewFit",
    "MODELS", "OPENCV_TERMS", "TSAI_TERMS", "DEFAULT_ESTIMATE", "parameter_names",
    "homography", "zhang_camera_matrix",
    "projection_sigma_px", "projection_sigma_summary", "projection_sigma_map", "write_pictures", "view_reprojections",
    "coverage_warning", "cross_validate", "CrossValidation", "projection_diff", "compare_camera_files",
    "ProjectionDiff",
]
