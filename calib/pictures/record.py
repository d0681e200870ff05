"""The reprojection record: what a picture of a fitted view needs, whatever solved it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Reprojection:
    """The points of one image (or one view) and where a fit puts them.

    Built by each solver's client (:meth:`calib.extrinsics.SolvedView.reprojections`,
    :func:`calib.handeye.station_reprojections`, :func:`calib.intrinsics.pictures.view_reprojections`),
    drawn by :mod:`calib.pictures`.

    Attributes
    ----------
    name : str
        What the pictures call it (a file stem, a view's name).
    uv_px : ndarray (N, 2)
        The detected (observed) points, px.
    residual_px : ndarray (N, 2)
        Reprojected minus detected, px.
    rms_px : float
        The fit's RMS reprojection error for this image or view, px.
    image : str or None
        The image file the points were detected in (an overlay is drawn on it).
    world_from_camera : ndarray (4, 4) or None
        The fitted pose, for the axes of the points' frame ("world": the world, mask or view
        frame), mm.
    camera : Camera or None
        The fitted camera that projects the axes.
    axis_mm : float or None
        Length of the drawn axes, mm; None: no axes.
    """

    name: str
    uv_px: np.ndarray
    residual_px: np.ndarray
    rms_px: float
    image: str | None = None
    world_from_camera: np.ndarray | None = None
    camera: object = None
    axis_mm: float | None = None

    @property
    def reprojected_px(self) -> np.ndarray:
        """Where the fit puts the points, px: ``uv_px + residual_px``."""
        return self.uv_px + self.residual_px
