"""The result of a many-view calibration, its JSON form and its camera file."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..camera.intrinsics import Camera
from ..io import strict_json
from ..io.opencv_yaml import opencv_distortion, write_camera_yaml
from ..transforms import make_transform
from .covariance import ViewBlockCovariance
from .projection import projection_sigma_map, projection_sigma_summary

__all__ = ["IntrinsicsResult", "ViewFit"]


@dataclass
class ViewFit:
    """One view at the minimum.

    Attributes
    ----------
    name : str
        Its image, shots (``a.png+b.png``), points file, or "view k".
    images : list of str
    rvec, tvec : ndarray (3,)
        camera_from_view (rad, mm), OpenCV's form.
    p_view_mm : ndarray (N, 3)
        The points used (outliers dropped with ``robust``).
    uv_px : ndarray (N, 2)
        Their observed pixels.
    residuals_px : ndarray (N, 2)
        Projected minus observed.
    point_index : ndarray (N,), int
        Their indices among the view's points as given.
    """

    name: str
    images: list
    rvec: np.ndarray
    tvec: np.ndarray
    p_view_mm: np.ndarray
    uv_px: np.ndarray
    residuals_px: np.ndarray
    point_index: np.ndarray

    @property
    def camera_from_view(self) -> np.ndarray:
        """(4, 4), mm."""
        return make_transform(cv2.Rodrigues(np.ascontiguousarray(self.rvec))[0], self.tvec)

    @property
    def rms_px(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residuals_px**2, axis=1))))

    @property
    def distance_mm(self) -> float:
        """Median depth of the view's points in the camera frame, mm."""
        R = cv2.Rodrigues(np.ascontiguousarray(self.rvec))[0]
        return float(np.median(self.p_view_mm @ R[2] + self.tvec[2]))

    def to_dict(self) -> dict:
        d = {"image" if self.images else "source": self.name}
        if len(self.images) > 1:
            d["images"] = list(self.images)
        d.update(camera_from_view=self.camera_from_view.tolist(), rvec=self.rvec.tolist(), tvec=self.tvec.tolist(),
                 rms_px=self.rms_px, n_points=len(self.uv_px))
        return d


@dataclass
class IntrinsicsResult:
    """Outcome of :func:`calib.calibrate_intrinsics`.

    Attributes
    ----------
    model : {"opencv", "tsai"}
    names : tuple of str
        The estimated intrinsics, in the order of ``x`` (:mod:`calib.intrinsics.model`).
    camera : Camera
        The solved camera.
    values : dict
        Every term of the model (estimated or kept).
    x : ndarray (P,)
        The parameter vector: intrinsics, then rvec, tvec of each view.
    covariance_blocks : ViewBlockCovariance
        ``σ² (JᵀJ)⁻¹`` of ``x`` in its blocks (O(K) in the views); :attr:`covariance` is the
        dense matrix.
    sigma_px : float
        The fitted pixel sigma, ``sqrt(SSE / (2N − P))``.
    views : list of ViewFit
        The views used (a view rejected with ``robust`` is left out).
    rejected : dict
        ``views`` (name, rms_px) and ``points`` (view, point index, residual_px) beyond the
        outlier threshold, ``threshold_px``, the robust ``sigma_px``, and ``dropped`` (True:
        they were left out of the fit).
    condition_number : float
        Of the column-equilibrated JᵀJ at the minimum.
    iterations : int
    image_size : (int, int)
        (width, height), px.
    warnings : list of str
        What may make the result wrong: e.g. a distortion term that is not estimated but held
        at a non-zero value of the start camera.
    cross_validation : CrossValidation or None
        The check of the lens model (:mod:`calib.intrinsics.crossval`); None when not run.
    """

    model: str
    names: tuple
    camera: Camera
    values: dict
    x: np.ndarray
    covariance_blocks: ViewBlockCovariance
    sigma_px: float
    views: list
    rejected: dict
    condition_number: float
    iterations: int
    image_size: tuple
    warnings: list = field(default_factory=list)
    cross_validation: object = None
    _maps: dict = field(default_factory=dict, init=False, repr=False, compare=False)  # projection_sigma_map's
    _dense: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)  # covariance, once made

    @property
    def covariance(self) -> np.ndarray:
        """``σ² (JᵀJ)⁻¹`` of ``x``, dense (P, P) with P = len(names) + 6 K: made on first use
        (O(K²) memory, 0.3 GB at 1000 views; :attr:`covariance_blocks` holds the same in O(K))."""
        if self._dense is None:
            self._dense = self.covariance_blocks.dense()
        return self._dense

    @property
    def camera_matrix(self) -> np.ndarray:
        """(3, 3), px."""
        return self.camera.camera_matrix()

    @property
    def dist_coeffs(self) -> np.ndarray:
        """OpenCV's coefficients (k1, k2, p1, p2, k3[, k4, k5, k6[, s1 ... s4[, tau_x, tau_y]]]) of
        :attr:`camera_matrix`; for
        tsai fitted to κ1 (:func:`calib.io.opencv_distortion`)."""
        return opencv_distortion(self.camera)[0]

    @property
    def rms_px(self) -> float:
        r = np.vstack([v.residuals_px for v in self.views])
        return float(np.sqrt(np.mean(np.sum(r**2, axis=1))))

    @property
    def n_points(self) -> int:
        return sum(len(v.uv_px) for v in self.views)

    @property
    def camera_from_view(self) -> list:
        """Each view's camera_from_view (4, 4)."""
        return [v.camera_from_view for v in self.views]

    @property
    def sigma(self) -> dict:
        """The standard deviation of each estimated intrinsic (its own unit)."""
        sd = np.sqrt(np.maximum(self.covariance_blocks.intrinsics.diagonal(), 0.0))
        return dict(zip(self.names, sd.tolist()))

    @property
    def distance_mm(self) -> float:
        """The median of the views' median point depths, mm."""
        return float(np.median([v.distance_mm for v in self.views]))

    def projection_sigma_map(self, distance_mm: float | None = None) -> tuple:
        """:func:`calib.intrinsics.projection.projection_sigma_map` at ``distance_mm`` (default
        :attr:`distance_mm`), its default grid: (us, vs, sigma); computed once per distance."""
        d = self.distance_mm if distance_mm is None else float(distance_mm)
        if d not in self._maps:
            self._maps[d] = projection_sigma_map(self.camera, self.model, self.names, self.covariance_blocks,
                                                 self.camera_from_view, self.image_size, d)
        return self._maps[d]

    def projection_sigma(self, distance_mm: float | None = None) -> dict:
        """:func:`calib.intrinsics.projection.projection_sigma_summary` at ``distance_mm``
        (default :attr:`distance_mm`)."""
        d = self.distance_mm if distance_mm is None else float(distance_mm)
        return projection_sigma_summary(self.camera, self.model, self.names, self.covariance_blocks,
                                        self.camera_from_view, self.image_size, d,
                                        sigma_map=self.projection_sigma_map(d)[2])

    def to_dict(self, distance_mm: float | None = None) -> dict:
        """The JSON result (docs/intrinsics.md, "JSON keys")."""
        d = {"model": self.model, "estimated": list(self.names), "camera_matrix": self.camera_matrix.tolist(),
             "dist_coeffs": self.dist_coeffs.tolist(), "image_size": [int(s) for s in self.image_size]}
        if self.model == "tsai":
            c = self.camera
            d.update(focal_mm=c.focal_mm, sx=c.sx, cx=c.cx, cy=c.cy, kappa1=c.kappa1)
        d.update(rms_px=self.rms_px, n_views=len(self.views), n_points=self.n_points,
                 condition_number=self.condition_number, iterations=self.iterations,
                 views=[v.to_dict() for v in self.views], rejected=self.rejected, warnings=list(self.warnings))
        unc = {"sigma": self.sigma, "covariance": {"names": list(self.names),
                                                   "matrix": self.covariance_blocks.intrinsics.tolist()},
               "sigma_px": self.sigma_px, "projection_sigma_px": self.projection_sigma(distance_mm)}
        d["uncertainty"] = unc
        d["cross_validation"] = self.cross_validation.to_dict() if self.cross_validation is not None else None
        return d

    def to_json(self, indent: int = 2) -> str:
        return strict_json.dumps(self.to_dict(), indent=indent)

    def summary(self) -> str:
        """A few lines for the terminal."""
        K, s = self.camera_matrix, self.sigma
        lines = [f"model {self.model}: {len(self.views)} views, {self.n_points} points, rms {self.rms_px:.4f} px "
                 f"(sigma {self.sigma_px:.4f} px)"]
        if self.model == "tsai":
            c = self.camera
            vals = {"f": c.focal_mm, "sx": c.sx, "cx": c.cx, "cy": c.cy, "kappa1": c.kappa1}
        else:
            vals = self.values
        lines.append("  " + "  ".join(f"{n} {vals[n]:.6g} ± {s[n]:.2g}" for n in self.names))
        lines.append(f"  camera_matrix fx {K[0, 0]:.6g} fy {K[1, 1]:.6g} cx {K[0, 2]:.6g} cy {K[1, 2]:.6g}")
        n_bad = len(self.rejected["views"]) + len(self.rejected["points"])
        if n_bad:
            what = "dropped" if self.rejected["dropped"] else "flagged (use robust to drop them)"
            lines.append(f"  outliers {what}: {len(self.rejected['views'])} views, {len(self.rejected['points'])} "
                         f"points beyond {self.rejected['threshold_px']:.3g} px")
        if self.cross_validation is not None:
            lines.append(self.cross_validation.summary_line())
        return "\n".join(lines + self.view_table())

    def view_table(self) -> list:
        """The summary's lines of the per-view table: each view's rms and largest residual (px),
        its points (those fitted) and its rejected points ("view" when the view itself is an
        outlier; "dropped" for a view dropped by robust, which has no fit)."""
        width = max([len(_short(v.name)) for v in self.views] + [len(_short(v["view"])) for v in self.rejected["views"]]
                    + [4])
        lines = [f"  {'view':<{width}}  {'rms px':>8}  {'max px':>8}  {'points':>6}  rejected"]
        bad_views = {v["view"] for v in self.rejected["views"]}
        counts = {}
        for p in self.rejected["points"]:
            counts[p["view"]] = counts.get(p["view"], 0) + 1
        for v in self.views:
            e = np.hypot(v.residuals_px[:, 0], v.residuals_px[:, 1])
            bad = "view" if v.name in bad_views else str(counts.get(v.name, 0))
            lines.append(f"  {_short(v.name):<{width}}  {v.rms_px:8.4f}  {e.max():8.4f}  {len(e):6d}  {bad}")
        if self.rejected["dropped"]:
            for v in self.rejected["views"]:
                lines.append(f"  {_short(v['view']):<{width}}  {v['rms_px']:8.4f}  {'':>8}  {'':>6}  dropped")
        return lines

    def write_camera(self, path: str) -> None:
        """Write the camera file (OpenCV FileStorage YAML) that :func:`calib.load_camera` reads back."""
        write_camera_yaml(path, self.camera, image_size=self.image_size,
                          extra={"rms_px": self.rms_px, "n_views": len(self.views)})


def _short(name: str, width: int = 40) -> str:
    """A view's name for a table: its file name, cut to its last ``width`` characters."""
    name = os.path.basename(name) or name
    return name if len(name) <= width else "…" + name[-(width - 1):]
