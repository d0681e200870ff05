"""The parameters of a many-view calibration and the projection of each view with its Jacobian.

Parameter vector (the layout that :mod:`calib.intrinsics.projection` reads)::

    x = [intrinsics (in ``names`` order), rvec_1, tvec_1, ..., rvec_K, tvec_K]

with ``rvec_k`` (rad) and ``tvec_k`` (mm) those of camera_from_view_k (OpenCV's, as
``cv2.solvePnP`` gives them; the view frame is the view's world or mask frame).

- model ``"opencv"``: ``names`` is the estimated subset, in this order, of
  :data:`OPENCV_TERMS` = (fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4,
  tau_x, tau_y): fx, fy, cx, cy in px, the distortion as OpenCV's ``dist_coeffs`` (k4-k6 the
  rational model's denominator, s1-s4 the thin prism, tau_x, tau_y the tilted sensor's angles,
  rad). The projection and its Jacobian are ``cv2.projectPoints``' own (d/d rvec, tvec, fx, fy,
  cx, cy, dist), with the shortest of OpenCV's 5, 8, 12 or 14 coefficients that holds every
  estimated or non-zero term.
- model ``"tsai"``: the estimated subset, in this order, of :data:`TSAI_TERMS` = (f, sx, cx,
  cy, kappa1), as :class:`calib.camera.Camera` defines them (f mm, S_x, C_x, C_y px, κ1 1/mm²);
  the projection and its analytic Jacobian are
  :class:`calib.extrinsics.ProjectionModel`'s (paper 2, eqs 1-2, with Tsai's κ1).

Board warp (either model, planar views on z = 0 only): the intrinsics may end with
:data:`WARP_TERMS` = (warp_x, warp_y), mm, mrcal's two-parameter bow of the target (its
``calobject_warp``; Kogan, mrcal documentation, "Board deformation"): each point of the board
moves along the board's z axis by ::

    Δz = warp_x · (1 − u_x²) + warp_y · (1 − u_y²),   u = (p_xy − centre) / half-width

with the board's extent (the bounding box of every view's points, :func:`board_extent`) scaled
to [−1, 1]: zero at the edges, ``warp_x + warp_y`` at the centre. Its Jacobian is exact:
``∂uv/∂Δz = (∂uv/∂t) R e_z`` (the projection depends on the camera-frame point
``p_camera = R p_view + t``, so ∂uv/∂p_camera is the Jacobian by t), times ``1 − u²``.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera.intrinsics import Camera
from ..camera.projection import ProjectionModel
from ..errors import InputError

__all__ = ["MODELS", "OPENCV_TERMS", "TSAI_TERMS", "TERMS", "DEFAULT_ESTIMATE", "POSE_NAMES", "WARP_TERMS",
           "parameter_names", "ViewModel", "start_values", "camera_from_values", "opencv_dist", "dist_length",
           "board_extent", "board_bend", "warped_points"]

MODELS = ("opencv", "tsai")
OPENCV_TERMS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4",
                "tau_x", "tau_y")
#: OpenCV's lengths of dist_coeffs: (k1, k2, p1, p2, k3), + (k4, k5, k6), + (s1 ... s4), + (tau_x, tau_y).
_DIST_LENGTHS = (5, 8, 12, 14)
TSAI_TERMS = ("f", "sx", "cx", "cy", "kappa1")
TERMS = {"opencv": OPENCV_TERMS, "tsai": TSAI_TERMS}
#: The distortion terms estimated by default; the projection terms (fx, fy, cx, cy or f, sx,
#: cx, cy) are always estimated unless ``estimate`` names some of them.
DEFAULT_ESTIMATE = {"opencv": ("k1", "k2", "p1", "p2"), "tsai": ("kappa1",)}
PROJECTION_TERMS = {"opencv": ("fx", "fy", "cx", "cy"), "tsai": ("f", "sx", "cx", "cy")}
POSE_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz")
#: The board warp's two bows, mm (module docstring); they come last among the estimated names.
WARP_TERMS = ("warp_x", "warp_y")
_ALIASES = {"center": ("cx", "cy"), "centre": ("cx", "cy"), "f": ("fx", "fy"), "rational": ("k4", "k5", "k6"),
            "thin_prism": ("s1", "s2", "s3", "s4"), "tilted": ("tau_x", "tau_y")}


def parameter_names(model: str, estimate=None) -> tuple:
    """The intrinsic names of the parameter vector, in its order.

    Parameters
    ----------
    model : {"opencv", "tsai"}
    estimate : iterable of str, str (comma-separated) or None
        Terms to estimate. Distortion terms (opencv: k1 ... k6; tsai: kappa1) are estimated
        only when named (None: :data:`DEFAULT_ESTIMATE`). The projection terms (opencv: fx, fy,
        cx, cy; tsai: f, sx, cx, cy) are all estimated unless some of them are named: then
        only those named are, and the others are kept from the camera file. For opencv,
        "f" means fx and fy, "center" cx and cy, "rational" k4, k5, k6 (OpenCV's
        CALIB_RATIONAL_MODEL), "thin_prism" s1 ... s4 (CALIB_THIN_PRISM_MODEL) and "tilted"
        tau_x, tau_y (CALIB_TILTED_MODEL).

    Returns
    -------
    tuple of str
        In the order of :data:`OPENCV_TERMS` or :data:`TSAI_TERMS`.

    Raises
    ------
    InputError
        An unknown model or term, or a term the model lacks.
    """
    if model not in MODELS:
        raise InputError(f"unknown model {model!r}: expected {' or '.join(MODELS)}")
    terms = TERMS[model]
    if estimate is None:
        estimate = DEFAULT_ESTIMATE[model]
    elif isinstance(estimate, str):
        estimate = [e.strip() for e in estimate.split(",") if e.strip()]
    chosen = []
    for e in estimate:
        names = (e,) if e in terms else _ALIASES.get(e, (e,))
        for n in names:
            if n not in terms:
                other = "tsai" if model == "opencv" else "opencv"
                if n in TERMS[other]:
                    raise InputError(f"the {model} model has no term {e!r} (its terms: {', '.join(terms)})")
                raise InputError(f"unknown term {e!r} to estimate: expected any of {', '.join(terms)}")
            chosen.append(n)
    projection = PROJECTION_TERMS[model]
    if not any(n in projection for n in chosen):
        chosen += projection
    return tuple(n for n in terms if n in chosen)


def start_values(model: str, camera: Camera) -> dict:
    """Every term's value in ``camera`` (the values of the terms that are not estimated).

    For opencv: fx, fy, cx, cy of ``camera.camera_matrix()`` (f from ``camera.focal_mm``; 1 px
    when it has none) and its OpenCV coefficients when they belong to that matrix, else 0.
    For tsai: f, sx, cx, cy, kappa1 of the camera (f 1 when it has none).
    """
    if model == "tsai":
        return {"f": camera.focal_mm or 1.0, "sx": camera.sx, "cx": camera.cx, "cy": camera.cy,
                "kappa1": camera.kappa1}
    K = camera.camera_matrix(focal_mm=camera.focal_mm or camera.sensor_dy_mm)
    v = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
    dist = np.zeros(len(OPENCV_TERMS) - 4)
    if camera.dist_coeffs is not None and np.allclose(camera.distortion_matrix, K.ravel(), rtol=1e-12, atol=0):
        d = np.asarray(camera.dist_coeffs)
        dist[:len(d)] = d
    v.update(zip(OPENCV_TERMS[4:], dist.tolist()))
    return {k: float(x) for k, x in v.items()}


def camera_from_values(model: str, values: dict, camera: Camera) -> Camera:
    """The solved :class:`~calib.camera.Camera` of every term's value.

    opencv: ``Camera.from_camera_matrix(K, dist, pixel_size_mm)`` with the start camera's pixel
    pitch (d_x, d_y) where it is known (else f in px), ``dist`` (:func:`opencv_dist`). tsai: the
    start camera with f, S_x, C_x, C_y and κ1 set.
    """
    if model == "tsai":
        return camera.replace(focal_mm=float(values["f"]), sx=float(values["sx"]), cx=float(values["cx"]),
                              cy=float(values["cy"]), kappa1=float(values["kappa1"]), dist_coeffs=None,
                              distortion_matrix=None)
    K = np.array([[values["fx"], 0.0, values["cx"]], [0.0, values["fy"], values["cy"]], [0.0, 0.0, 1.0]])
    pitch = (camera.dx_mm, camera.sensor_dy_mm) if camera.pitch_known else None
    return Camera.from_camera_matrix(K, opencv_dist(values), pitch)


def opencv_dist(values: dict) -> np.ndarray:
    """OpenCV's dist_coeffs of the values: the shortest of 5, 8, 12 or 14 that holds every
    non-zero term."""
    d = np.array([values[n] for n in OPENCV_TERMS[4:]], dtype=float)
    return d[:dist_length(np.flatnonzero(d))]


def dist_length(indices) -> int:
    """The shortest of OpenCV's lengths of dist_coeffs (5, 8, 12, 14) that holds the
    coefficients of ``indices`` (0 for k1)."""
    last = max(indices, default=0)
    return next(n for n in _DIST_LENGTHS if n > last)


def board_extent(p_views) -> tuple[np.ndarray, np.ndarray]:
    """The board's centre and half-widths in x and y, mm (2,) each: of the bounding box of every
    view's points (the views of one target, each in the target's frame).

    Raises
    ------
    InputError
        A point off the board's plane z = 0, or a board without width in x or y.
    """
    p = np.vstack([np.asarray(q, dtype=float) for q in p_views])
    lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
    half = (hi - lo) / 2
    if np.any(np.abs(p[:, 2]) > 1e-9 * max(1.0, float(np.max(np.abs(p[:, :2]))))):
        raise InputError("the board warp needs planar views with every point on the board's plane z = 0")
    if not np.all(half > 0):
        raise InputError("the board warp needs a board with points spread in both x and y")
    return (lo + hi) / 2, half


def board_bend(p_view: np.ndarray, extent) -> np.ndarray:
    """``1 − u_x², 1 − u_y²`` of each point (N, 2): the board's z offset per mm of warp_x, warp_y
    (module docstring); ``extent`` from :func:`board_extent`."""
    centre, half = extent
    u = (np.asarray(p_view, dtype=float)[:, :2] - centre) / half
    return 1.0 - u * u


def warped_points(p_view: np.ndarray, extent, warp_mm) -> np.ndarray:
    """The board's points (N, 3) with the warp's z offsets (``warp_mm`` = (warp_x, warp_y), mm)."""
    p = np.array(p_view, dtype=float)
    p[:, 2] += board_bend(p, extent) @ np.asarray(warp_mm, dtype=float)
    return p


class ViewModel:
    """The projection of one view's points, its residuals and Jacobian.

    Parameters
    ----------
    model : {"opencv", "tsai"}
    names : tuple of str
        The estimated intrinsics (:func:`parameter_names`).
    fixed : dict
        Every term's value (those not in ``names`` are kept).
    camera : Camera
        The start camera (pitches, N_cx, N_fx for tsai).
    p_view : ndarray (N, 3), mm
    uv_px : ndarray (N, 2), px, observed.
    extent : (ndarray (2,), ndarray (2,)) or None
        The board's centre and half-widths (:func:`board_extent`) when ``names`` ends with
        :data:`WARP_TERMS` (the board warp estimated), else None.
    """

    def __init__(self, model: str, names: tuple, fixed: dict, camera: Camera, p_view: np.ndarray,
                 uv_px: np.ndarray, extent=None):
        self.model, self.fixed = model, dict(fixed)
        self.p = np.ascontiguousarray(p_view, dtype=float)
        self.uv = np.ascontiguousarray(uv_px, dtype=float)
        self.obs = self.uv.reshape(-1)
        self.all_names = tuple(names)
        self.names = tuple(n for n in names if n not in WARP_TERMS)
        if len(self.names) != len(self.all_names) and (extent is None or self.all_names[-2:] != WARP_TERMS):
            raise InputError("the board warp's terms come last, both, with the board's extent")
        warped = len(self.names) != len(self.all_names)
        self._bend_points = board_bend(self.p, extent) if warped else None  # (N, 2)
        self._bend = np.repeat(self._bend_points, 2, 0) if warped else None  # (2N, 2): rows u, v of each point
        names = self.names
        if model == "opencv":
            used = [i for i, n in enumerate(OPENCV_TERMS[4:]) if n in self.names or fixed[n]]
            self._ndist = dist_length(used)
            self._cols = [6 + OPENCV_TERMS.index(n) for n in self.names]
            self._index = [OPENCV_TERMS.index(n) for n in self.names]
            self._base = np.array([fixed[n] for n in OPENCV_TERMS])
        else:
            base = camera.replace(focal_mm=float(fixed["f"]), sx=float(fixed["sx"]), cx=float(fixed["cx"]),
                                  cy=float(fixed["cy"]), kappa1=float(fixed["kappa1"]), dist_coeffs=None,
                                  distortion_matrix=None)
            self._tsai = ProjectionModel(base, POSE_NAMES + self.names, self.p)

    def evaluate(self, a: np.ndarray, pose: np.ndarray, jacobian: bool = True):
        """Residuals, projected minus observed, (2N,) px (u, v of each point in turn), and
        with ``jacobian`` their derivatives: (2N, 6) by the pose (rvec, tvec) and (2N, P) by
        the intrinsics ``a`` (the warp's columns last, module docstring)."""
        if self._bend is None:
            return self._evaluate(self.p, a, pose, jacobian)
        n = len(self.names)
        p = self.p.copy()
        p[:, 2] += self._bend_points @ a[n:]
        out = self._evaluate(p, a[:n], pose, jacobian)
        if not jacobian:
            return out
        r, B, A = out
        full = np.empty((len(r), n + 2))
        full[:, :n] = A
        dz = B[:, 3:6] @ cv2.Rodrigues(pose[:3].copy())[0][:, 2]  # ∂uv/∂t R e_z
        np.multiply(dz[:, None], self._bend, out=full[:, n:])
        return r, B, full

    def _evaluate(self, p, a, pose, jacobian):
        if self.model == "opencv":
            v = self._base.copy()
            v[self._index] = a
            K = np.array([[v[0], 0.0, v[2]], [0.0, v[1], v[3]], [0.0, 0.0, 1.0]])
            uv, jac = cv2.projectPoints(p, pose[:3], pose[3:6], K, v[4:4 + self._ndist])
            r = uv.reshape(-1) - self.obs
            if not jacobian:
                return r
            return r, jac[:, :6], jac[:, self._cols]
        if p is not self.p:
            self._tsai.p, self._tsai.pT = p, np.ascontiguousarray(p.T)
        x = np.concatenate([pose, a])
        if not jacobian:
            return self._tsai.residuals_px(self._tsai.residuals(x, self._tsai.observed(self.uv))).reshape(-1)
        r, J = self._tsai.residuals_and_jacobian(x, self.uv)
        return r, J[:, :6], J[:, 6:]
