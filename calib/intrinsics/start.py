"""The start of a many-view calibration: the intrinsics in closed form, then each view's pose.

- Planar views: Zhang's closed-form method (Z. Zhang, "A flexible new technique for camera
  calibration", IEEE Trans. PAMI 22(11), 2000, sections 2-3 and appendix B). A homography
  per view (``cv2.findHomography``), the constraints ``v12ᵀ b = 0`` and
  ``(v11 − v22)ᵀ b = 0`` of each (his eq 8) stacked as ``V b = 0``, solved by the SVD, and K
  from ``B = λ K⁻ᵀ K⁻¹`` with zero skew (``B12 = 0``: K has no skew term here, as in OpenCV).
  Two views at different tilts determine fx, fy, cx and cy; one view determines fx and fy
  with the centre kept from the camera file. Used when every view is planar, or (opencv) when
  three or more are.
- Otherwise the first non-coplanar (3-D or z-stage) view: f and S_x from paper 2's linear
  method (:func:`calib.solve_extrinsics`, f free), with the centre of the camera file (also
  when Zhang's system gives no camera matrix).
- Then every view's pose: from its homography for a planar view (Zhang, section 3.1), by
  ``cv2.solvePnP`` with the start matrix and no distortion for a non-coplanar one.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera.intrinsics import Camera
from ..camera.points import classify_points, plane_frame
from ..errors import CalibrationError, DegenerateConfigurationError
from ..extrinsics.solve import solve_extrinsics
from ..transforms import apply_transform, invert_transform, make_transform
from .model import camera_from_values

__all__ = ["FRONTAL_DEG", "PARALLEL_DEG", "default_camera", "homography", "homography_pose", "zhang_camera_matrix",
           "view_poses", "start_intrinsics", "is_planar", "plane_normal"]

#: Planar views all closer than this to parallel with the image plane leave f unobservable.
FRONTAL_DEG = 3.0
#: Planar views whose planes all lie within this angle of each other leave the centre (with
#: fx and fy) unobservable (Zhang, section 3.3). Lens distortion alone makes parallel planes
#: look up to ~3 deg apart (k1 = -0.12 over a 1280 x 960 image).
PARALLEL_DEG = 5.0


def is_planar(p_view: np.ndarray) -> bool:
    """True when the view's points lie in one plane (:func:`calib.extrinsics.classify_points`)."""
    return classify_points(p_view) == "coplanar"


def homography(xy: np.ndarray, uv_px: np.ndarray) -> np.ndarray:
    """The homography (3, 3) with ``uv ~ H [x, y, 1]``: ``cv2.findHomography`` on all points (its
    normalised DLT, refined on the pixel error), as calib's target checks use it.

    Parameters
    ----------
    xy : ndarray (N, 2)
        Points on the plane (z = 0 in the plane's frame), mm; N >= 4.
    uv_px : ndarray (N, 2)
        Their pixels.

    Raises
    ------
    DegenerateConfigurationError
        OpenCV finds no homography (e.g. three of four points on a line).
    """
    H, _ = cv2.findHomography(np.asarray(xy, float), np.asarray(uv_px, float), 0)
    if H is None:
        raise DegenerateConfigurationError(f"no homography from the {len(xy)} points of a planar view")
    return H / H[2, 2]


def _v(H: np.ndarray, i: int, j: int) -> np.ndarray:
    """Zhang's v_ij (eq 8) without the skew column: the coefficients of (B11, B22, B13, B23, B33)."""
    hi, hj = H[:, i], H[:, j]
    return np.array([hi[0] * hj[0], hi[1] * hj[1], hi[2] * hj[0] + hi[0] * hj[2], hi[2] * hj[1] + hi[1] * hj[2],
                     hi[2] * hj[2]])


def zhang_camera_matrix(homographies: list, centre_px=None) -> np.ndarray:
    """K (3, 3) with zero skew from the homographies of planar views (Zhang, section 3.1).

    Parameters
    ----------
    homographies : list of (3, 3) arrays
        Pixel-from-plane homographies, one per view.
    centre_px : (float, float) or None
        The image centre to hold (one view suffices then); None: solved (two views or more).

    Returns
    -------
    ndarray (3, 3)

    Raises
    ------
    DegenerateConfigurationError
        ``V b = 0`` does not give a positive-definite B (parallel or frontal views).
    """
    # pixels scaled to about ±1 around a centre for the conditioning: H' = T H, K = T⁻¹ K'
    c = np.zeros(2) if centre_px is None else np.asarray(centre_px, dtype=float)
    if centre_px is None:
        h = np.array([H[:2, 2] / H[2, 2] for H in homographies])
        c = h.mean(axis=0)
    s = 1.0 / max(np.abs(c).max(), 1.0)
    T = np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])
    rows = []
    for H in homographies:
        Hn = T @ H
        Hn = Hn / np.linalg.norm(Hn)
        rows += [_v(Hn, 0, 1), _v(Hn, 0, 0) - _v(Hn, 1, 1)]
    V = np.array(rows)
    cols = [0, 1, 4] if centre_px is not None else [0, 1, 2, 3, 4]
    _, sv, vt = np.linalg.svd(V[:, cols], full_matrices=len(V) < len(cols))
    b = np.zeros(5)
    b[cols] = vt[-1]
    if b[0] < 0:
        b = -b
    B11, B22, B13, B23, B33 = b
    if B11 <= 0 or B22 <= 0:
        raise DegenerateConfigurationError("Zhang's system V b = 0 gives no camera matrix (the views are parallel "
                                           "or frontal): tilt the target between views", rank=int(np.sum(sv > 0)))
    cx, cy = -B13 / B11, -B23 / B22
    lam = B33 - B13 * B13 / B11 - B23 * B23 / B22
    if lam / B11 <= 0 or lam / B22 <= 0:
        raise DegenerateConfigurationError("Zhang's system V b = 0 gives no focal length (the views are parallel "
                                           "or frontal): tilt the target between views")
    Kn = np.array([[np.sqrt(lam / B11), 0.0, cx], [0.0, np.sqrt(lam / B22), cy], [0.0, 0.0, 1.0]])
    return np.linalg.solve(T, Kn)


def default_camera(views: list, image_size) -> Camera:
    """The start camera when none is given: the centre at the image's centre, ((W − 1)/2,
    (H − 1)/2) px as OpenCV's calibrateCamera starts it; fx and fy from Zhang's closed form
    with that centre held (:func:`zhang_camera_matrix`) on the planar views, else max(W, H) px
    (paper 2's linear method then starts f from a non-coplanar view); no distortion; the pixel
    pitch unknown (f in px).

    Parameters
    ----------
    views : list of (p_view (N, 3) mm, uv_px (N, 2))
    image_size : (int, int)
        (width, height), px.

    Returns
    -------
    Camera
    """
    w, h = image_size
    centre = ((w - 1) / 2.0, (h - 1) / 2.0)
    fx = fy = float(max(w, h))
    Hs = []
    for p, uv in views:
        frame = plane_frame(p) if is_planar(p) else None
        if frame is not None:
            Hs.append(homography(apply_transform(invert_transform(frame), p)[:, :2], uv))
    if Hs:
        try:
            K = zhang_camera_matrix(Hs, centre)
            fx, fy = float(K[0, 0]), float(K[1, 1])
        except DegenerateConfigurationError:
            pass  # frontal or parallel views: start_intrinsics says so with the placeholder focal
    return Camera.from_camera_matrix(np.array([[fx, 0.0, centre[0]], [0.0, fy, centre[1]], [0.0, 0.0, 1.0]]))


def view_poses(views: list, K: np.ndarray) -> np.ndarray:
    """Each view's camera_from_view as (K, 6) rows [rvec (rad), tvec (mm)], by ``cv2.solvePnP``
    with ``K`` and no distortion."""
    out = np.empty((len(views), 6))
    for k, (p, uv) in enumerate(views):
        ok, rvec, tvec = cv2.solvePnP(p, uv, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise DegenerateConfigurationError(f"view {k + 1}: no pose from solvePnP")
        out[k, :3], out[k, 3:] = rvec.ravel(), tvec.ravel()
    return out


def homography_pose(H: np.ndarray, K: np.ndarray) -> np.ndarray:
    """camera_from_plane (4, 4) of a plane's homography (Zhang, section 3.1): ``r1 = λ K⁻¹ h1``,
    ``r2 = λ K⁻¹ h2``, ``t = λ K⁻¹ h3``, ``λ = 1 / |K⁻¹ h1|``, r3 = r1 × r2, then the nearest
    rotation (SVD); the sign of λ puts the plane in front of the camera."""
    M = np.linalg.solve(K, H)
    lam = 2.0 / (np.linalg.norm(M[:, 0]) + np.linalg.norm(M[:, 1]))
    if M[2, 2] < 0:
        lam = -lam
    r1, r2, t = lam * M[:, 0], lam * M[:, 1], lam * M[:, 2]
    U, _, Vt = np.linalg.svd(np.column_stack([r1, r2, np.cross(r1, r2)]))
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
    return make_transform(R, t)


def plane_normal(H: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The unit normal (3,) in the camera frame of a plane with homography H, ``n ∝ Kᵀ l`` with
    ``l = H⁻ᵀ (0, 0, 1)`` the plane's vanishing line: parallel planes share l, so their normals
    come out parallel whatever the error of K."""
    n = K.T @ np.linalg.solve(H.T, [0.0, 0.0, 1.0])
    return n / np.linalg.norm(n)


def _pose_row(camera_from_view: np.ndarray) -> np.ndarray:
    return np.concatenate([cv2.Rodrigues(np.ascontiguousarray(camera_from_view[:3, :3]))[0].ravel(),
                           camera_from_view[:3, 3]])


def _check_planar_geometry(normals: np.ndarray, names: tuple) -> None:
    """Frontal and parallel planar views, from their plane normals in the camera frame (M, 3)."""
    normals = normals * np.where(normals[:, 2:3] < 0, -1.0, 1.0)
    tilt = np.degrees(np.arccos(np.clip(np.abs(normals[:, 2]), 0.0, 1.0)))
    focal = {"fx", "fy", "f"} & set(names)
    n = len(normals)
    if focal and tilt.max() < FRONTAL_DEG:
        raise DegenerateConfigurationError(
            f"all {n} view{'s are' if n > 1 else ' is'} frontal (the target within {tilt.max():.2g} deg of parallel to "
            "the image plane): the focal length is not observable; tilt the target by 10 deg or more")
    if n > 1:
        spread = np.degrees(np.arccos(np.clip(np.abs(normals @ normals.T).min(), 0.0, 1.0)))
        if {"cx", "cy"} & set(names) and focal and spread < PARALLEL_DEG:
            raise DegenerateConfigurationError(
                f"all {n} views are parallel (their planes within {spread:.2g} deg of each other): the focal length "
                "and the image centre are not observable together; tilt the target in different directions")


def start_intrinsics(model: str, names: tuple, fixed: dict, views: list, camera: Camera) -> tuple[dict, np.ndarray]:
    """Start values of every term, and each view's pose.

    Parameters
    ----------
    model : {"opencv", "tsai"}
    names : tuple of str
        The estimated terms.
    fixed : dict
        Every term's value in the camera file (:func:`calib.intrinsics.model.start_values`).
    views : list of (p_view (N, 3) mm, uv_px (N, 2))
    camera : Camera

    Returns
    -------
    values : dict
        Every term: the estimated ones started, the others as ``fixed``.
    poses : ndarray (K, 6)
        rvec, tvec of each camera_from_view.

    Raises
    ------
    DegenerateConfigurationError
        Tsai's S_x without a non-coplanar view; one planar view for fx, fy, cx and cy; frontal
        or parallel planar views.
    """
    values = dict(fixed)
    frames = [plane_frame(p) if is_planar(p) else None for p, _ in views]
    planar = [k for k, f in enumerate(frames) if f is not None]
    general = [k for k, f in enumerate(frames) if f is None]
    centre_free = bool({"cx", "cy"} & set(names))
    if model == "tsai" and "sx" in names and not general:
        raise DegenerateConfigurationError(
            f"Tsai's S_x needs a non-coplanar view (a 3-D target, or z-stage shots of a planar one), and all "
            f"{len(views)} views are planar: keep S_x from the camera file (estimate f,cx,cy,kappa1) or use the "
            "opencv model")
    Hs = {k: homography(apply_transform(invert_transform(frames[k]), views[k][0])[:, :2], views[k][1])
          for k in planar}
    file_K = _matrix(model, fixed, camera)
    if not general:
        _check_planar_geometry(np.array([plane_normal(Hs[k], file_K) for k in planar]), names)
        if centre_free and len(planar) < 2:
            raise DegenerateConfigurationError(
                "1 planar view cannot determine the focal length and the image centre: at least 2 views at different "
                "tilts are needed (3 or more recommended), or a non-coplanar view; or keep the centre (estimate "
                "without cx, cy)")
    lin = None
    if planar and (not general or model == "opencv" and len(planar) >= 3):
        keep = None if centre_free and len(planar) >= 2 else (fixed["cx"], fixed["cy"])
        try:
            K = zhang_camera_matrix(list(Hs.values()), keep)
        except DegenerateConfigurationError:
            if not general:
                raise
        else:
            lin = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}
            if model == "tsai":
                lin = {"f": K[1, 1] * camera.sensor_dy_mm, "cx": K[0, 2], "cy": K[1, 2]}
    if lin is None:
        p, uv = views[general[0]]
        cam = camera.replace(cx=fixed["cx"], cy=fixed["cy"], kappa1=0.0, dist_coeffs=None, distortion_matrix=None,
                             focal_mm=camera.focal_mm or 1.0, model="tsai")
        try:
            res = solve_extrinsics(p, uv, cam, method="linear", fix_focal=False,
                                   fix_sx=model == "tsai" and "sx" not in names)
        except CalibrationError as exc:
            raise type(exc)(f"the start from view {general[0] + 1} (paper 2's linear method): {exc}") from None
        Kl = res.camera.camera_matrix()
        lin = {"fx": Kl[0, 0], "fy": Kl[1, 1]} if model == "opencv" else {"f": res.camera.focal_mm,
                                                                          "sx": res.camera.sx}
    for n in names:
        if n in lin:
            values[n] = float(lin[n])
    K = _matrix(model, values, camera)
    poses = np.empty((len(views), 6))
    for k in planar:
        poses[k] = _pose_row(homography_pose(Hs[k], K) @ invert_transform(frames[k]))
    if general:
        poses[general] = view_poses([views[k] for k in general], K)
    return values, poses


def _matrix(model: str, values: dict, camera: Camera) -> np.ndarray:
    """The camera matrix of the values (no distortion)."""
    if model == "tsai":
        return camera_from_values("tsai", {**values, "kappa1": 0.0}, camera).camera_matrix()
    return np.array([[values["fx"], 0.0, values["cx"]], [0.0, values["fy"], values["cy"]], [0.0, 0.0, 1.0]])
