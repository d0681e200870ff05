"""Many minimal solves at once, for MSAC (:mod:`.robust`): paper 2's linear method on K
minimal sets in a few stacked numpy operations, and the reprojection errors of all points
under every hypothesis in one array operation.

The mathematics is that of :func:`calib.extrinsics.solve_pose` with ``method="linear"`` on
each set (all pairs of its points make the lines):

- 6 points, general: the 15 lines give eq 9 (15 × 9); the pivot is r22 unless the
  homogeneous solution has |r22| below AUTO_PIVOT_RATIO of its largest rotation entry
  (:mod:`.linear`); the pivoted system is solved by the eigendecomposition of the normal
  matrix of its column-equilibrated matrix, rejected when its condition number reaches
  MINIMAL_MAX_CONDITION; R, f and the S_x
  ratio follow as in :func:`calib.extrinsics.linear.recover_general`, then S_x and the
  translation (eqs 11–16).
- 4 points, coplanar target: the 6 lines give the reduced system (6 × 6) in the target's
  plane frame, recovered as in :func:`calib.extrinsics.linear.recover_coplanar`; of R and
  Rz(π)·R the one with fewer points behind the camera, then the smaller image-plane
  residual, is kept (as :func:`calib.extrinsics.solve_pose`).

Each valid hypothesis is then polished by one Gauss–Newton step of its pose (and of f when
it is estimated, general sets) on the reprojection error of its own m points
(:func:`polish_poses`): the linear solution of a minimal set is far from that set's
maximum-likelihood pose (the 8-unknown system ignores the orthonormality of R), and one step
brings it close, so that the best hypothesis's inlier count, which sets the number of draws,
is near the true one. With exact data the step is zero.

A set that :func:`calib.extrinsics.solve_pose` would refuse (rank loss, a mask parallel to
the image plane with f unknown, no candidate in front) is marked invalid; a general set
whose pose puts all its points behind the camera is marked ``behind``. General sets whose
geometry is not clearly "general without a lone point off a plane" (see
:func:`calib.extrinsics.geometry.prepare_geometry`) are left to the caller (``fallback``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..camera.intrinsics import Camera, tsai_distortion_factor
from ..camera.points import PLANAR_TOL
from ..transforms import apply_transform, invert_transform, matrices_from_rvecs
from .linear import AUTO_PIVOT_RATIO, MIN_TILT_DEG, resolve_pivot

_PAIRS = {m: np.triu_indices(m, 1) for m in (4, 6)}
#: A minimal set's line system is refused at this condition number (solve_pose refuses at
#: :data:`calib.extrinsics.linear.MAX_CONDITION`; a minimal set this ill-conditioned gives no
#: useful hypothesis, and the bound stays far above the rounding of the normal matrix).
MINIMAL_MAX_CONDITION = 1e6
_R22 = {"general": 4, "coplanar": 3}
_N_ENTRIES = {"general": 6, "coplanar": 4}


class Hypotheses(NamedTuple):
    """K pose hypotheses (:func:`solve_minimal`).

    Attributes
    ----------
    R : ndarray (K, 3, 3)
        Rotation of world_from_camera.
    t : ndarray (K, 3)
        Camera centre in the world, mm.
    focal_mm : ndarray (K,)
    sx : ndarray (K,)
    valid : ndarray (K,) bool
        The set gave a pose (in front of the camera).
    behind : ndarray (K,) bool
        The pose puts all the set's points behind the camera (general sets only).
    fallback : ndarray (K,) bool
        Sets not solved here (their geometry needs :func:`calib.extrinsics.solve_pose`'s checks).
    condition : ndarray (K,)
        Condition number of each set's column-equilibrated pivoted line system,
        ``sqrt(λ_max / λ_2)`` of its normal matrix (inf where not solved).
    pivot : ndarray (K,) int
        The unknown each set's system was divided by (index in
        :data:`calib.extrinsics.linear.GENERAL_UNKNOWNS` or ``COPLANAR_UNKNOWNS``).
    """

    R: np.ndarray
    t: np.ndarray
    focal_mm: np.ndarray
    sx: np.ndarray
    valid: np.ndarray
    behind: np.ndarray
    fallback: np.ndarray
    condition: np.ndarray
    pivot: np.ndarray


class MinimalSolver:
    """Batched minimal solves for one view's points.

    Parameters
    ----------
    p : ndarray (N, 3), world mm
    uv : ndarray (N, 2), observed px
    camera : Camera
    kind : {"general", "coplanar"}
        Of all N points (:func:`calib.extrinsics.classify_points`).
    world_from_plane : ndarray (4, 4) or None
        The plane frame of a coplanar target (:func:`calib.extrinsics.plane_frame`).
    focal_mm : float or None
        f held fixed, or None (estimated).
    fix_sx : bool
    pivot : "auto", "r22" or int
    polish : bool
        Polish each valid hypothesis by one Gauss–Newton step (:func:`polish_poses`; default).
        False gives the linear solutions themselves.
    """

    def __init__(self, p: np.ndarray, uv: np.ndarray, camera: Camera, kind: str,
                 world_from_plane: np.ndarray | None = None, *, focal_mm: float | None = None,
                 fix_sx: bool = False, pivot: int | str = "auto", polish: bool = True):
        self.p, self.uv, self.camera, self.kind = p, uv, camera, kind
        self.polish = bool(polish)
        self.focal_mm, self.fix_sx = focal_mm, bool(fix_sx)
        self.pivot = None if pivot == "auto" or kind not in _R22 else resolve_pivot(pivot, kind)
        self.xy = camera.pixels_to_image_mm(uv)
        # undistorted pixels, for the image-plane coordinates at another S_x
        self.uv_ideal = camera.undistort_pixels(uv) if camera.dist_coeffs is not None else uv
        self.world_from_plane = world_from_plane
        self.p_plane = None if world_from_plane is None else apply_transform(invert_transform(world_from_plane), p)

    # -- the solves ------------------------------------------------------------------------

    def solve(self, idx: np.ndarray) -> Hypotheses:
        """Solve the minimal sets ``idx`` (K, m) of point indices (m = 6 general, 4 coplanar)."""
        if self.kind == "general":
            return self._general(idx)
        if self.kind == "coplanar":
            return self._coplanar(idx)
        K = len(idx)  # collinear points: every set goes to the single solve, which explains the failure
        return Hypotheses(np.tile(np.eye(3), (K, 1, 1)), np.zeros((K, 3)), np.ones(K), np.ones(K), np.zeros(K, bool),
                          np.zeros(K, bool), np.ones(K, bool), np.full(K, np.inf), np.zeros(K, int))

    def _lines(self, P: np.ndarray, X: np.ndarray, m: int):
        """World directions (K, L, 3) and normalised image lines (K, L, 3) of all pairs of each set."""
        i, j = _PAIRS[m]
        d = P[:, j] - P[:, i]
        d /= np.sqrt(np.einsum("klc,klc->kl", d, d))[..., None]
        a, b = X[:, i], X[:, j]
        lines = np.stack([a[..., 1] - b[..., 1], b[..., 0] - a[..., 0], a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]],
                         axis=-1)
        norm = np.sqrt(lines[..., 0] ** 2 + lines[..., 1] ** 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            lines /= norm[..., None]
        return d, lines, norm.min(axis=1) > 0

    def _solve_lines(self, H: np.ndarray, kind: str):
        """The pivoted least-squares solution of each system H (K, L, n): the homogeneous
        unknowns (K, n) with 1 at the pivot, whether the system had full rank, its condition
        number (K,) and the pivot (K,) int.

        One eigendecomposition ``HsᵀHs = V diag(λ) Vᵀ`` of the column-equilibrated H gives
        both the homogeneous solution (the eigenvector of the smallest λ, which chooses the
        pivot as :mod:`.linear` does) and the pivoted solution: minimising ``|H m|`` with
        ``m_p = 1`` is the least-squares solution of the pivoted system, ``y ∝ (HsᵀHs)⁻¹ e_p
        = Σ_i v_i v_ip / λ_i`` in the equilibrated unknowns. The pivoted system loses rank
        when the second smallest λ does (condition number ``sqrt(λ_max / λ_2)`` at
        MINIMAL_MAX_CONDITION) or when the pivot's entry of the homogeneous solution
        vanishes. (The normal matrix of a 15 × 9 system costs half its SVD; its eigenvalues
        carry rounding of ε λ_max, which the bound on the condition number stays far above.)"""
        K, _, n = H.shape
        scale = np.sqrt(np.einsum("kln,kln->kn", H, H))
        ok = scale.min(axis=1) > 0
        scale[~ok] = 1.0
        Hs = H / scale[:, None, :]
        lam, V = np.linalg.eigh(Hs.transpose(0, 2, 1) @ Hs)  # ascending
        null = V[:, :, 0]
        if self.pivot is None:
            entries = np.abs((null / scale)[:, :_N_ENTRIES[kind]])
            r22 = _R22[kind]
            piv = np.where(entries[:, r22] >= AUTO_PIVOT_RATIO * entries.max(axis=1), r22, entries.argmax(axis=1))
        else:
            piv = np.full(K, self.pivot)
        vp = np.take_along_axis(V, piv[:, None, None], axis=1)[:, 0, :]  # (K, n): entry p of every v_i
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ok &= lam[:, 1] > lam[:, -1] / MINIMAL_MAX_CONDITION**2
            ok &= np.abs(vp[:, 0]) > 1e-10 * np.abs(null).max(axis=1)
            weight = (lam[:, :1] / lam) * vp  # λ_min v_ip / λ_i: 1 · v_ip for the null vector
            y = (V @ weight[:, :, None])[..., 0]
            mvec = y / scale
            mvec /= np.take_along_axis(mvec, piv[:, None], axis=1)
        ok &= np.isfinite(mvec).all(axis=1)
        mvec[~ok] = 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            cond = np.where(ok, np.sqrt(lam[:, -1] / lam[:, 1]), np.inf)
        return mvec, ok, cond, piv

    def _xy_at(self, idx: np.ndarray, sx: np.ndarray) -> np.ndarray:
        """Image-plane mm (K, m, 2) of the points ``idx`` at S_x ``sx`` (K,)."""
        c = self.camera
        X = self.xy[idx]
        change = sx != c.sx
        if change.any():
            uv = self.uv_ideal[idx[change]]
            xy = np.empty(uv.shape)
            xy[..., 0] = (uv[..., 0] - c.cx) * (c.dx_mm / sx[change])[:, None]
            xy[..., 1] = (uv[..., 1] - c.cy) * c.sensor_dy_mm
            if c.kappa1 != 0.0:
                xy *= (1.0 + c.kappa1 * np.sum(xy**2, axis=-1))[..., None]
            X = X.copy()
            X[change] = xy
        return X

    def _general(self, idx: np.ndarray) -> Hypotheses:
        K, m = idx.shape
        P = self.p[idx]
        fallback = ~clearly_general(P)
        d, lines, ok = self._lines(P, self.xy[idx], m)
        H = (lines[..., :, None] * d[..., None, :]).reshape(K, -1, 9)  # H[:, :, 3a+b] = line_a d_b
        H[~ok] = np.eye(H.shape[1], 9)  # placeholder for undefined lines, marked invalid
        mvec, full, cond, piv = self._solve_lines(H, "general")
        ok &= full & ~fallback
        M = mvec.reshape(K, 3, 3).transpose(0, 2, 1)  # column-major vec(M)
        norms = np.sqrt(np.einsum("kij,kij->kj", M, M))
        with np.errstate(divide="ignore", invalid="ignore"):
            R0 = M / norms[:, None, :]
            ok &= np.isfinite(R0).all(axis=(1, 2))
        R0[~ok] = np.eye(3)
        R0 *= np.where(np.linalg.det(R0) < 0, -1.0, 1.0)[:, None, None]
        R = _nearest_rotations(R0)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = norms[:, 1] / norms[:, 2] if self.focal_mm is None else np.full(K, float(self.focal_mm))
            ratio = norms[:, 0] / norms[:, 1]
        c = self.camera
        sx = np.full(K, c.sx) if self.fix_sx else c.sx * ratio
        ok &= np.isfinite(f) & (f != 0) & np.isfinite(sx) & (sx > 0)
        f, sx = np.where(ok, f, 1.0), np.where(ok, sx, c.sx)
        X = self._xy_at(idx, sx)
        t, spread = _translations(R, f, P, X)
        ok &= spread
        z = ((P - t[:, None, :]) @ R[:, :, 2:3])[..., 0]
        behind = ok & ~(z > 0).any(axis=1)
        ok &= ~behind
        if self.polish and ok.any():
            R, t, f = self._polish(ok, R, t, f, sx, P, X, free_f=self.focal_mm is None)
        return Hypotheses(R, t, f, sx, ok, behind, fallback, cond, piv)

    def _polish(self, ok, R, t, f, sx, P, X, free_f: bool):
        """:func:`polish_poses` of the hypotheses ``ok`` (K,) bool; the others unchanged."""
        c = self.camera
        Rp, tp, fp = polish_poses(R[ok], t[ok], f[ok], P[ok], X[ok], sx[ok] / c.dx_mm, 1.0 / c.sensor_dy_mm,
                                  free_f=free_f, check=self.kind == "coplanar")
        R, t, f = R.copy(), t.copy(), f.copy()
        R[ok], t[ok], f[ok] = Rp, tp, fp
        return R, t, f

    def _coplanar(self, idx: np.ndarray) -> Hypotheses:
        K, m = idx.shape
        P, X = self.p[idx], self.xy[idx]
        Q = self.p_plane[idx][..., :2]
        cq = Q - Q.mean(axis=1, keepdims=True)
        sv = np.linalg.svd(cq, compute_uv=False)
        ok = sv[:, 1] > PLANAR_TOL * sv[:, 0]  # not collinear
        d, lines, good = self._lines(self.p_plane[idx], X, m)
        ok &= good
        H = (lines[..., :, None] * d[..., None, :2]).reshape(K, -1, 6)  # [lD, mD, lE, mE, lF, mF]
        H[~ok] = np.eye(6)
        mv, full, cond, piv = self._solve_lines(H, "coplanar")
        ok &= full
        B = np.stack([np.stack([mv[:, 0], mv[:, 2]], -1), np.stack([mv[:, 1], mv[:, 3]], -1)], 1)  # (K, 2, 2)
        sB = np.linalg.svd(B, compute_uv=False)
        s = np.where(sB[:, 0] > 0, sB[:, 0], 1.0)
        ok &= sB[:, 0] > 0
        C = B / s[:, None, None]
        h = mv[:, 4:6] / s[:, None]
        if self.focal_mm is None:
            tilt = np.degrees(np.arccos(np.clip(sB[:, 1] / s, 0.0, 1.0)))
            u1, u2 = C[:, 0], C[:, 1]
            a = np.stack([h[:, 0] ** 2, h[:, 1] ** 2, h[:, 0] * h[:, 1]], -1)
            rhs = np.stack([1 - np.sum(u1 * u1, -1), 1 - np.sum(u2 * u2, -1), -np.sum(u1 * u2, -1)], -1)
            aa = np.sum(a * a, -1)
            with np.errstate(divide="ignore", invalid="ignore"):
                f2 = np.where(aa > 0, np.sum(a * rhs, -1) / aa, 0.0)
            ok &= (tilt >= MIN_TILT_DEG) & (f2 > 0)
            f = np.sqrt(np.where(ok, f2, 1.0))
        else:
            f = np.full(K, float(self.focal_mm))
        rows = np.concatenate([C, f[:, None, None] * h[:, :, None]], axis=2)  # (K, 2, 3)
        M = np.concatenate([rows, np.cross(rows[:, 0], rows[:, 1])[:, None, :]], axis=1)
        M[~ok] = np.eye(3)
        Rp = _nearest_rotations(M)
        Wr = self.world_from_plane[:3, :3]
        best = None
        for cand in (Rp, Rp * np.array([-1.0, -1.0, 1.0])[None, :, None]):  # R and Rz(π)·R
            Rw = Wr @ cand
            t, spread = _translations(Rw, f, P, X)
            pc = (P - t[:, None, :]) @ Rw
            with np.errstate(divide="ignore", invalid="ignore"):
                proj = f[:, None, None] * pc[..., :2] / pc[..., 2:3]
            n_behind = np.count_nonzero(pc[..., 2] <= 0, axis=1)
            sse = np.sum((proj - X) ** 2, axis=(1, 2))
            if best is None:
                best = [Rw, t, n_behind, sse, spread]
                continue
            take = (n_behind < best[2]) | ((n_behind == best[2]) & (sse < best[3]))
            best[0] = np.where(take[:, None, None], Rw, best[0])
            best[1] = np.where(take[:, None], t, best[1])
            best[2] = np.where(take, n_behind, best[2])
            best[4] = np.where(take, spread, best[4])
        R, t, n_behind, _, spread = best
        ok &= spread & (n_behind < m)
        sx = np.full(K, self.camera.sx)
        if self.polish and ok.any():
            R, t, f = self._polish(ok, R, t, f, sx, P, X, free_f=False)
        none = np.zeros(K, bool)
        return Hypotheses(R, t, f, sx, ok, none, none, cond, piv)

    # -- the scores ------------------------------------------------------------------------

    def squared_errors(self, hyp: Hypotheses, which: np.ndarray | None = None) -> np.ndarray:
        """Squared reprojection errors (V, N) px² of all points under the hypotheses ``which``
        (default the valid ones), inf for a point behind the camera."""
        which = np.flatnonzero(hyp.valid) if which is None else which
        return squared_errors(self.camera, hyp.R[which], hyp.t[which], hyp.focal_mm[which], hyp.sx[which],
                              self.p, self.uv)


def squared_errors(camera: Camera, R: np.ndarray, t: np.ndarray, focal_mm: np.ndarray, sx: np.ndarray,
                   p: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Squared reprojection errors (K, N) px² of points ``p`` (N, 3) observed at ``uv`` (N, 2)
    under K poses (R (K, 3, 3), t (K, 3) of world_from_camera) with f (K,) and S_x (K,);
    inf for a point behind the camera (camera z ≤ 0) or a non-finite projection. The
    projection is :meth:`Camera.project` (distortion applied)."""
    pc = (p[None, :, :] - t[:, None, :]) @ R  # matmul: a quarter of einsum's time
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        xy = focal_mm[:, None, None] * pc[..., :2] / pc[..., 2:3]
        if camera.kappa1 != 0.0:
            xy = xy * tsai_distortion_factor(np.hypot(xy[..., 0], xy[..., 1]), camera.kappa1)[..., None]
        xy[..., 0] *= (sx / camera.dx_mm)[:, None]
        xy[..., 0] += camera.cx
        xy[..., 1] /= camera.sensor_dy_mm
        xy[..., 1] += camera.cy
        if camera.dist_coeffs is not None:
            # the distortion acts on ideal pixels with the file's own matrix: one call for all hypotheses
            flat = xy.reshape(-1, 2)
            finite = np.isfinite(flat).all(axis=1)
            flat[finite] = camera.image_mm_to_pixels(
                (flat[finite] - (camera.cx, camera.cy)) * (camera.dx_mm, camera.sensor_dy_mm), sx=1.0)
        e2 = np.sum((xy - uv[None]) ** 2, axis=-1)
    return np.where(np.isfinite(e2) & (pc[..., 2] > 0), e2, np.inf)


def polish_poses(R: np.ndarray, t: np.ndarray, focal_mm: np.ndarray, P: np.ndarray, X: np.ndarray,
                 px_per_mm_x: np.ndarray, px_per_mm_y: float, *, free_f: bool = False, check: bool = True):
    """One Gauss–Newton step of K poses on the reprojection error of their own points.

    The error is that of the pinhole projection on the image plane (eq 1), ``f (x_c, y_c) / z_c``
    against X, in pixels (the x row scaled by ``px_per_mm_x``, the y row by ``px_per_mm_y``;
    the lens distortion is already removed from X). The step is ``(JᵀJ)⁻¹ Jᵀ r`` over the
    camera_from_world rotation (a left increment, applied by Rodrigues' formula), its
    translation and, with ``free_f``, f; the normal matrix gets a relative ridge of 1e-12 on
    its diagonal, so that a nearly singular one gives a finite step.

    Parameters
    ----------
    R : ndarray (K, 3, 3)
        Rotation of world_from_camera.
    t : ndarray (K, 3)
        Camera centre in the world, mm.
    focal_mm : ndarray (K,)
    P : ndarray (K, m, 3), world mm
    X : ndarray (K, m, 2), image-plane mm (undistorted), observed
    px_per_mm_x : ndarray (K,)
        S_x / d_x of each hypothesis.
    px_per_mm_y : float
        1 / d_y.
    free_f : bool
        Step f too.
    check : bool
        Keep a step only where it lowers the error of the points (below). Without the check
        (general sets, where a step from the linear solution of a clean set lowers it, and the
        step of a set with an outlier makes a hypothesis as useless as before) only a
        non-finite step is refused: the scoring of every point then judges the hypothesis.

    Returns
    -------
    R, t, focal_mm
        As given, after the step. A hypothesis whose step does not lower the error of its
        points (from a poor start an undamped step can overshoot; halving it was tried and cost
        more draws' time than it saved), or puts one of them behind the camera, is returned
        unchanged.
    """
    Rc = R.transpose(0, 2, 1)  # camera_from_world
    tc = -(Rc @ t[:, :, None])[..., 0]
    pc = P @ R + tc[:, None, :]
    K, m = pc.shape[:2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u, v = pc[..., 0] / pc[..., 2], pc[..., 1] / pc[..., 2]
        fx, fy = focal_mm[:, None] * px_per_mm_x[:, None], focal_mm[:, None] * px_per_mm_y  # px
        n = 7 if free_f else 6
        J = np.zeros((K, m, 2, n))  # d(pixel residual)/d(rotation, translation, f)
        J[..., 0, 0], J[..., 0, 1], J[..., 0, 2] = -fx * u * v, fx * (1.0 + u * u), -fx * v
        J[..., 1, 0], J[..., 1, 1], J[..., 1, 2] = -fy * (1.0 + v * v), fy * u * v, fy * u
        fxz, fyz = fx / pc[..., 2], fy / pc[..., 2]
        J[..., 0, 3], J[..., 0, 5] = fxz, -fxz * u
        J[..., 1, 4], J[..., 1, 5] = fyz, -fyz * v
        if free_f:
            J[..., 0, 6], J[..., 1, 6] = px_per_mm_x[:, None] * u, px_per_mm_y * v
        r = np.empty((K, m, 2))
        r[..., 0] = (X[..., 0] * px_per_mm_x[:, None] - fx * u)
        r[..., 1] = (X[..., 1] * px_per_mm_y - fy * v)
        J = J.reshape(K, 2 * m, n)
        JT = J.transpose(0, 2, 1)
        A = JT @ J
        g = JT @ r.reshape(K, 2 * m, 1)
        diag = np.einsum("kii->ki", A)
        diag += 1e-12 * diag.max(axis=1, keepdims=True)  # writes A's diagonal (a view)
        try:
            d = np.linalg.solve(A, g)[..., 0]
        except np.linalg.LinAlgError:  # an exactly singular normal matrix: no step at all
            return R, t, focal_mm
        R_new, t_new, f_new, sse_new = _stepped(Rc, tc, focal_mm, d, P, X, px_per_mm_x, px_per_mm_y, free_f,
                                                error=check)
    better = sse_new < np.sum(r * r, axis=(1, 2)) if check else np.isfinite(d).all(axis=1)
    R_new[~better], t_new[~better], f_new[~better] = R[~better], t[~better], focal_mm[~better]
    return R_new, t_new, f_new


def _stepped(Rc, tc, focal_mm, d, P, X, px_per_mm_x, px_per_mm_y, free_f, error: bool = True):
    """The poses of :func:`polish_poses` after the steps d (K, 6 or 7): world_from_camera R, t,
    f and (with ``error``, else None) the squared pixel error of their points (inf where one is
    behind the camera or f ≤ 0)."""
    E = matrices_from_rvecs(d[:, :3])
    Rc_new = E @ Rc
    tc_new = (E @ tc[:, :, None])[..., 0] + d[:, 3:6]
    f_new = focal_mm + d[:, 6] if free_f else focal_mm.copy()
    if not error:
        R_new = Rc_new.transpose(0, 2, 1)
        return R_new, -(R_new @ tc_new[:, :, None])[..., 0], f_new, None
    pc = P @ Rc_new.transpose(0, 2, 1) + tc_new[:, None, :]
    wx = px_per_mm_x[:, None]
    ex = (X[..., 0] - f_new[:, None] * pc[..., 0] / pc[..., 2]) * wx
    ey = (X[..., 1] - f_new[:, None] * pc[..., 1] / pc[..., 2]) * px_per_mm_y
    sse = np.sum(ex * ex + ey * ey, axis=1)
    sse[~(np.isfinite(sse) & (pc[..., 2] > 0).all(axis=1) & (f_new > 0))] = np.inf  # also a non-finite step
    R_new = Rc_new.transpose(0, 2, 1)
    return R_new, -(R_new @ tc_new[:, :, None])[..., 0], f_new, sse


def draw_minimal_sets(rng: np.random.Generator, n: int, m: int, k: int) -> np.ndarray:
    """k sets (k, m) of m distinct indices below n, each uniform over the m-subsets."""
    out = rng.integers(0, n, (k, m))
    while True:
        s = np.sort(out, axis=1)
        dup = (s[:, 1:] == s[:, :-1]).any(axis=1)
        if not dup.any():
            return out
        out[dup] = rng.integers(0, n, (int(dup.sum()), m))


def clearly_general(P: np.ndarray) -> np.ndarray:
    """(K,) bool: the sets P (K, m, 3), m ≥ 5, are far from planar (so "general" for
    :func:`calib.extrinsics.classify_points`) and have no point alone off a plane (the bound of
    :func:`calib.extrinsics.geometry.prepare_geometry`'s fast path, batched). False means "not
    shown"."""
    m = P.shape[1]
    d = P - P.mean(axis=1, keepdims=True)
    w, V = np.linalg.eigh(d.transpose(0, 2, 1) @ d)  # ascending
    wmin, wmax = w[:, 0], w[:, 2]
    good = wmin > 1e-6 * wmax
    w = np.where(good[:, None], w, 1.0)
    y = d @ V
    h = ((y * y) @ (1.0 / w)[:, :, None])[..., 0]
    return good & ((wmin / w[:, 2]) * (1.0 - (m / (m - 1)) * h.max(axis=1)) > 1e-9)


def _nearest_rotations(M: np.ndarray) -> np.ndarray:
    """The rotations (K, 3, 3) nearest the matrices M (K, 3, 3) (polar decomposition by SVD)."""
    U, _, Vt = np.linalg.svd(M)
    flip = np.linalg.det(U @ Vt) < 0
    U[flip, :, 2] *= -1.0
    return U @ Vt


def _translations(R: np.ndarray, f: np.ndarray, P: np.ndarray, X: np.ndarray):
    """Camera centres (K, 3) by eqs 14–16 (the closed form of
    :func:`calib.extrinsics.translation.translation_from_points`), and whether the image
    points of each set are distinct (K,) bool."""
    q = (P @ R).transpose(0, 2, 1)  # (x', y', z') of every point, (K, 3, m)
    xyT = X.transpose(0, 2, 1)  # (K, 2, m)
    b = xyT * q[:, 2:3] - f[:, None, None] * q[:, :2]
    mean = xyT.mean(axis=2)
    centred = xyT - mean[..., None]
    spread = np.sum(centred * centred, axis=(1, 2))
    ok = spread > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.sum(centred * b, axis=(1, 2)) / np.where(ok, spread, 1.0)
        pp = np.empty((len(R), 3))
        pp[:, :2] = (mean * z[:, None] - b.mean(axis=2)) / f[:, None]
        pp[:, 2] = z
    return (R @ pp[:, :, None])[..., 0], ok
