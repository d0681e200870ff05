"""Camera extrinsics of one view (paper 2): image lines (:mod:`.lines`), the 8-unknown line
system and its coplanar reduction (:mod:`.linear`, eq 9), the translation (:mod:`.translation`,
eqs 11-16), recursive least squares (:mod:`.rls`, eqs 19-20), maximum-likelihood refinement
(:mod:`.refine`, on the camera's :class:`~calib.camera.projection.ProjectionModel` and
:mod:`calib.lsq`), the geometry of the points (:mod:`.geometry`), a view's options
(:class:`ViewOptions`, :mod:`.options`), the solve from all points (:mod:`.pose`), MSAC
(:mod:`.robust`), the front door :func:`solve_extrinsics` (:mod:`.solve`), its
:class:`ExtrinsicsResult` (:mod:`.result`), and the views of a batch of images solved one by one
(:mod:`.views`).

``Result`` is the same class as :class:`ExtrinsicsResult`: the name the JSON format is documented
under (the keys of ``Result.to_dict()``)."""

from ..camera.points import classify_points, plane_frame, reprojection_residuals
from ..camera.projection import ESTIMABLE, ProjectionModel
from .geometry import check_cheirality, lone_point_off_plane
from .linear import LinearSystem, RotationSolution, rotation_from_lines
from .lines import LineCorrespondences, lines_from_explicit, lines_from_points
from .options import METHODS, ViewOptions
from .pose import solve_pose
from .refine import Refinement, refine, uncertainty
from .result import ExtrinsicsResult
from .rls import IncrementalExtrinsics, RecursiveLeastSquares
from .robust import ransac_extrinsics
from .solve import solve_extrinsics, solve_extrinsics_from_lines
from .translation import translation_from_lines, translation_from_points
from .views import Batch, SolvedView, solve_views

#: The contract's name of :class:`ExtrinsicsResult` (the JSON result is ``Result.to_dict()``).
Result = ExtrinsicsResult

__all__ = [
    "LineCorrespondences", "lines_from_points", "lines_from_explicit",
    "LinearSystem", "RotationSolution", "rotation_from_lines",
    "translation_from_lines", "translation_from_points",
    "IncrementalExtrinsics", "RecursiveLeastSquares",
    "ESTIMABLE", "ProjectionModel", "Refinement", "refine", "uncertainty",
    "ransac_extrinsics",
    "METHODS", "ViewOptions", "solve_extrinsics", "solve_extrinsics_from_lines", "solve_pose", "ExtrinsicsResult",
    "Result", "SolvedView", "Batch", "solve_views",
    "classify_points", "plane_frame", "lone_point_off_plane", "check_cheirality", "reprojection_residuals",
]
