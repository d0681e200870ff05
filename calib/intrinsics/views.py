"""The views of a many-view calibration, checked: :class:`~calib.targets.DetectedView` objects
(points in the view's frame and their pixels, as :func:`calib.targets.views_from_detections`
forms them from images) or plain (p_view_mm, uv_px) pairs.
"""

from __future__ import annotations

import numpy as np

from ..checks import check_correspondences
from ..errors import InputError
from ..targets.views import DetectedView

__all__ = ["as_views"]


def as_views(views) -> list:
    """Views from (p_view_mm, uv_px) pairs or :class:`~calib.targets.DetectedView` objects, checked
    (shapes, NaN, duplicate points); unnamed views are called "view 1", "view 2", ..."""
    if isinstance(views, DetectedView) or not hasattr(views, "__len__") or len(views) == 0:
        raise InputError("Expected `views` to be a non-empty list of (p_view_mm, uv_px) pairs or DetectedView objects")
    out = []
    for k, v in enumerate(views):
        name = f"view {k + 1}"
        if isinstance(v, DetectedView):
            p, uv, name, images, size = v.p_view_mm, v.uv_px, v.name or name, v.images, v.image_size
        else:
            try:
                p, uv = v
            except (TypeError, ValueError):
                raise InputError(f"{name}: expected a (p_view_mm, uv_px) pair or a DetectedView") from None
            images, size = [], None
        try:
            p, uv = check_correspondences(p, uv, ("p_view_mm", "uv_px"))
        except InputError as exc:
            raise exc.with_source(name) from None
        out.append(DetectedView(np.ascontiguousarray(p), np.ascontiguousarray(uv), name, list(images), size))
    return out
