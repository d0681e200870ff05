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
from .model import warped_points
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
    board_extent : (ndarray (2,), ndarray (2,)) or None
        With the board warp estimated (``names`` ends with warp_x, warp_y): the board's centre
        and half-widths in x and y, mm (:func:`calib.intrinsics.model.board_extent`).
    fold : dict
        The valid radius of the radial distortion (:func:`calib.intrinsics.foldover.fold_report`).
    validation : dict or None
        The leave-one-view-out jackknife and prediction
        (:func:`calib.intrinsics.validation.leave_one_view_out`); None when it was not run.
    cross_validation : CrossValidation or None
        The check of the lens model (:mod:`calib.intrinsics.crossval`); None when not run.
    detected : dict or None
        View name -> (p_view_mm (N, 3), uv_px (N, 2)): every point of the view as given, the
        rejected ones too (what the lens-model check may take back,
        :func:`calib.intrinsics.solver.check_points`); None when not known.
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
    board_extent: tuple | None = None
    fold: dict = field(default_factory=lambda: {"folds": False})
    validation: dict | None = None
    cross_validation: object = None
    detected: dict | None = field(default=None, repr=False, compare=False)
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
        """The standard deviation of each estimated intrinsic (its own unit), from
        :attr:`covariance_blocks` (by default the view-clustered estimate, ``covariance`` of
        :func:`calib.calibrate_intrinsics`)."""
        sd = np.sqrt(np.maximum(self.covariance_blocks.intrinsics.diagonal(), 0.0))
        return dict(zip(self.names, sd.tolist()))

    @property
    def board_warp(self) -> dict | None:
        """The board warp, None when it is not estimated: ``x_mm``, ``y_mm`` (the bows warp_x,
        warp_y), ``sigma_x_mm``, ``sigma_y_mm``, ``centre_mm`` (their sum: the z offset of the
        board's centre) and ``extent_mm`` ([[x_min, x_max], [y_min, y_max]], where the bows are
        zero), mm."""
        if self.board_extent is None:
            return None
        s, (c, h) = self.sigma, self.board_extent
        return {"x_mm": self.values["warp_x"], "y_mm": self.values["warp_y"], "sigma_x_mm": s["warp_x"],
                "sigma_y_mm": s["warp_y"], "centre_mm": self.values["warp_x"] + self.values["warp_y"],
                "extent_mm": [[float(c[i] - h[i]), float(c[i] + h[i])] for i in range(2)]}

    def board_points(self, p_view: np.ndarray) -> np.ndarray:
        """Points of the board (N, 3), mm, as the fit sees them: with the warp's z offsets when
        it is estimated, else as given."""
        if self.board_extent is None:
            return np.asarray(p_view, dtype=float)
        return warped_points(p_view, self.board_extent, (self.values["warp_x"], self.values["warp_y"]))

    @property
    def sigma_iid(self) -> dict:
        """The standard deviation of each estimated intrinsic if the pixel errors were
        independent, ``σ² (JᵀJ)⁻¹`` (the model σ)."""
        sd = np.sqrt(np.maximum(self.covariance_blocks.iid().intrinsics.diagonal(), 0.0))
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
                 views=[v.to_dict() for v in self.views], rejected=self.rejected, warnings=list(self.warnings),
                 board_warp=self.board_warp)
        unc = {"sigma": self.sigma, "covariance": {"names": list(self.names),
                                                   "matrix": self.covariance_blocks.intrinsics.tolist()},
               "sigma_px": self.sigma_px, "projection_sigma_px": self.projection_sigma(distance_mm),
               "method": self.covariance_blocks.method, "sigma_iid": self.sigma_iid,
               "distortion_valid_radius": self.fold}
        d["uncertainty"] = unc
        if self.validation is not None:
            d["validation"] = {k: v for k, v in self.validation.items() if k != "warnings"}
            if "views" in d["validation"]:
                d["validation"]["views"] = [{"view": v.name, **x} for v, x in zip(self.views, self.validation["views"])]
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
            vals = {**self.values, "f": c.focal_mm, "sx": c.sx, "cx": c.cx, "cy": c.cy, "kappa1": c.kappa1}
        else:
            vals = self.values
        lines.append("  " + "  ".join(f"{n} {vals[n]:.6g} ± {s[n]:.2g}" for n in self.names))
        lines.append(f"  camera_matrix fx {K[0, 0]:.6g} fy {K[1, 1]:.6g} cx {K[0, 2]:.6g} cy {K[1, 2]:.6g}")
        w = self.board_warp
        if w is not None:
            lines.append(f"  board warp (bow, mm): x {w['x_mm']:.4g} ± {w['sigma_x_mm']:.2g}, y {w['y_mm']:.4g} ± "
                         f"{w['sigma_y_mm']:.2g}; the board's centre {w['centre_mm']:.4g} mm off its plane")
        lines += self.sigma_lines()
        lines += self.outlier_lines()
        if self.cross_validation is not None:
            lines.append(self.cross_validation.summary_line())
        return "\n".join(lines + self.view_table())

    def outlier_lines(self, most: int = 10) -> list:
        """The summary's lines of the outliers: their count, and the views and (up to ``most``)
        points themselves, largest first."""
        rv, rp = self.rejected["views"], self.rejected["points"]
        if not (rv or rp):
            return []
        what = "dropped" if self.rejected["dropped"] else "kept (keep-outliers)"
        lines = [f"  outliers {what}: {len(rv)} views, {len(rp)} points beyond {self.rejected['threshold_px']:.3g} px "
                 f"(robust sigma {self.rejected['sigma_px']:.3g} px)"]
        lines += [f"    view {_short(v['view'])}: median {v['median_px']:.3g} px" for v in rv]
        worst = sorted(rp, key=lambda p: -p["residual_px"])
        lines += [f"    {_short(p['view'])} point {p['point']}: {p['residual_px']:.3g} px" for p in worst[:most]]
        if len(worst) > most:
            lines.append(f"    ... {len(worst) - most} more points (JSON rejected)")
        return lines

    def sigma_lines(self) -> list:
        """The summary's lines of the σ: reported (its method), iid, and the jackknife with its
        ratio and the prediction of a left-out view; the valid radius when the distortion folds."""
        s, iid = self.sigma, self.sigma_iid
        cov = self.covariance_blocks
        if cov.method != "iid":
            what = {"cr2": "view-clustered sandwich, CR2", "cr3": "view-clustered, CR3: each view left out, linearised",
                    "vc": "variance components, view jitter"}[cov.method]
            lines = [f"  sigma ({what}): " + "  ".join(f"{n} {s[n]:.2g}" for n in self.names),
                     "  sigma if pixel errors were independent: " + "  ".join(f"{n} {iid[n]:.2g}" for n in self.names)]
        else:
            why = f": {cov.n_views} views are too few for the view-clustered sandwich" \
                if cov.n_views <= cov.n_intrinsics else ""
            why = ": leaving one view out leaves the intrinsics undetermined" if cov.undetermined else why
            lines = [f"  sigma (independent pixel errors{why})"]
        if self.validation is not None and "skipped" in self.validation:
            lines.append(f"  leave-one-view-out validation skipped: {self.validation['skipped']}")
        elif self.validation is not None:
            v = self.validation
            lines.append("  jackknife sigma (leave one view out): "
                         + "  ".join(f"{n} {v['sigma'][n]:.2g} ({v['ratio'][n]:.2f}x)" for n in self.names))
            lines.append(f"  a new view is predicted to within {v['prediction_rms_px']:.3g} px rms (each view left "
                         f"out in turn; fit rms {self.rms_px:.3g} px)")
        if self.fold.get("folds"):
            f = self.fold
            lines.append(f"  distortion valid to {f['px'][0]:.0f} px from the centre (normalised radius "
                         f"{f['normalised']:.3g}); {f['corners_beyond']} image corners beyond it")
        return lines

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
