"""A batch of views solved one by one: each :class:`~calib.targets.DetectedView` of the images
(the mask's shots together, every other image alone) gets its own :func:`solve_extrinsics`.
A view that fails is reported and skipped; it never loses the others."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera.intrinsics import Camera
from ..errors import CalibrationError
from ..pictures import Reprojection
from ..targets.masks import Mask
from ..targets.views import Failure, named, view_name, views_from_detections
from .result import ExtrinsicsResult
from .solve import solve_extrinsics


@dataclass
class SolvedView:
    """One solved view.

    Attributes
    ----------
    images : list of str
        One image, or the shots that were combined.
    detections : list of Detection
        One per image, in the same order.
    offsets_mm : list of ndarray (3,) or None
        Shot translation of each image (None for a plain view).
    result : ExtrinsicsResult
    """

    images: list
    detections: list
    offsets_mm: list
    result: ExtrinsicsResult

    @property
    def name(self) -> str:
        return view_name(self.images)

    def point_slices(self) -> list:
        """Slice of each image's points in the view's stacked points."""
        out, start = [], 0
        for d in self.detections:
            out.append(slice(start, start + len(d.ids)))
            start += len(d.ids)
        return out

    def world_points(self, mask: Mask) -> np.ndarray:
        return np.vstack([mask.world_points(d.p_mask, t) for d, t in zip(self.detections, self.offsets_mm)])

    def reprojections(self, mask: Mask) -> list:
        """One :class:`~calib.pictures.Reprojection` per image: its detections, their residuals
        through the solved pose and camera, the view's RMS, and the world axes (3 mask spacings)."""
        r = self.result
        return [Reprojection(path, d.uv_px, r.residuals_px[piece], r.rms_px, image=path,
                             world_from_camera=r.world_from_camera, camera=r.camera, axis_mm=3 * mask.spacing_mm)
                for path, d, piece in zip(self.images, self.detections, self.point_slices())]

    def to_dict(self) -> dict:
        d = {"image": self.name}
        if len(self.images) > 1:
            d["images"] = list(self.images)
        d.update(self.result.to_dict())
        return d


@dataclass
class Batch:
    """All views of one run, and the images that failed.

    Attributes
    ----------
    views : list of SolvedView
    errors : list of Failure
        Every image or view that failed, in input order.
    """

    views: list = field(default_factory=list)
    errors: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """The batch JSON (README, "Command line")."""
        return {"views": [v.to_dict() for v in self.views],
                "errors": [{"image": f.image, "error": f.message} for f in self.errors]}


def solve_views(detected: list, mask: Mask, camera: Camera, **options) -> Batch:
    """Group detections into views (:func:`calib.targets.views_from_detections`) and solve each.

    Parameters
    ----------
    detected : list of (path, Detection or None, CalibrationError or None)
        From :func:`calib.targets.detect_all`.
    mask : Mask
    camera : Camera
    **options
        Passed to :func:`calib.solve_extrinsics` (method, fix_focal, fix_sx, estimate, robust, ...);
        without fix_focal or "f" in estimate, f follows the camera (kept for an ``opencv``
        camera matrix, estimated for a ``tsai`` camera).

    Returns
    -------
    Batch
    """
    views, failures = views_from_detections(detected, mask)
    batch = Batch(errors=failures)
    for view in views:
        try:
            result = solve_extrinsics(view.p_view_mm, view.uv_px, camera, **options)
        except CalibrationError as exc:
            what = "images " + ", ".join(view.images) if len(view.images) > 1 else f"image {view.images[0]}"
            batch.errors.append(Failure(view.name, named(exc, what)))
            continue
        batch.views.append(SolvedView(view.images, view.detections, [mask.shot_offset(p) for p in view.images],
                                      result))
    return batch
