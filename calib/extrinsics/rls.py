"""Recursive least squares for the line system (paper 2, eqs 19–20).

    x(k+1) = x(k) + g(k+1) [b(k+1) − a(k+1)ᵀ x(k)]
    g = P a / (λ + aᵀ P a)
    P ← (P − g aᵀ P) / λ

Initialised exactly from a first batch (``P = (AᵀA)⁻¹``, ``x`` the batch solution,
eq 19), it equals batch least squares at every later step to rounding when λ = 1.
With λ < 1 it equals the least squares in which a row that is j rows old has
weight λʲ (older rows are forgotten).
"""

from __future__ import annotations

import numpy as np

from ..camera.intrinsics import Camera
from ..camera.points import classify_points
from ..checks import check_array, check_correspondences
from ..errors import DegenerateConfigurationError, InputError, PointsBehindCameraError
from ..transforms import apply_transform, invert_transform
from .geometry import prepare_geometry
from .linear import COPLANAR_UNKNOWNS, GENERAL_UNKNOWNS, MAX_CONDITION, build_system, pivot_is_small, recover
from .lines import lines_from_points
from .options import ViewOptions
from .pose import linear_result, pose_from_rotation, solve_pose
from .result import ExtrinsicsResult


class RecursiveLeastSquares:
    """Recursive least squares for ``A x = b`` (eqs 19–20).

    Parameters
    ----------
    A0 : ndarray, shape (M0, K)
        First batch of rows; must have full column rank.
    b0 : ndarray, shape (M0,)
    forgetting : float
        λ in (0, 1]; 1 means no forgetting.

    Attributes
    ----------
    x : ndarray, shape (K,)
        Current estimate.
    P : ndarray, shape (K, K)
        Current (AᵀΛA)⁻¹, with Λ the forgetting weights.
    n_rows : int
        Rows absorbed so far.
    """

    def __init__(self, A0: np.ndarray, b0: np.ndarray, forgetting: float = 1.0):
        if not 0.0 < forgetting <= 1.0:
            raise InputError(f"Expected `forgetting` in (0, 1], got {forgetting!r}")
        self.forgetting = float(forgetting)
        info = A0.T @ A0
        self.P = np.linalg.inv(info)
        self.x = np.linalg.solve(info, A0.T @ b0)
        self.n_rows = len(A0)

    def update(self, a: np.ndarray, b: float) -> np.ndarray:
        """Absorb one row ``aᵀ x = b`` (eq 20) and return the new estimate."""
        lam = self.forgetting
        Pa = self.P @ a
        g = Pa / (lam + a @ Pa)
        self.x = self.x + g * (b - a @ self.x)
        self.P = (self.P - np.outer(g, Pa)) / lam
        self.P = 0.5 * (self.P + self.P.T)  # keep it symmetric against rounding
        self.n_rows += 1
        return self.x

    def update_rows(self, A: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Absorb rows one at a time, in order (eq 20 for each)."""
        for a_k, b_k in zip(A, b):
            self.update(a_k, b_k)
        return self.x

    def condition_number(self) -> float:
        """Condition number of the (weighted) system after column equilibration,
        from the information matrix P⁻¹."""
        info = np.linalg.inv(self.P)
        d = 1.0 / np.sqrt(np.diag(info))
        s = np.linalg.svd(info * np.outer(d, d), compute_uv=False)
        return float(np.sqrt(s[0] / s[-1])) if s[-1] > 0 else float("inf")


class IncrementalExtrinsics:
    """Update the pose with every new point, without re-solving (paper 2, §III).

    Each new point adds a line with every earlier point; their rows of eq 9 are
    absorbed by recursive least squares, and the translation (eqs 11–16) is
    recomputed from all points.

    Parameters
    ----------
    camera : Camera
    forgetting : float
        λ in (0, 1] of eq 20 (1: no forgetting, the estimate equals batch least squares).
    fix_focal : bool or None
        As in :func:`calib.solve_extrinsics`: None (default) follows the camera (an
        ``opencv`` camera's f kept, a ``tsai`` camera's estimated).
    fix_sx : bool
        As in :func:`calib.solve_extrinsics`.
    pivot : "auto", "r22" or int
        Normalisation, chosen once at the first estimate.

    Notes
    -----
    The first estimate is a batch solve once the points determine the pose: 6 points
    in general position, or 4 coplanar points (then the coplanar system is used).
    If a later point leaves the plane of a coplanar start, the general system is
    started afresh from a batch solve of all points; until the points determine
    it, the last coplanar estimate is returned.

    Examples
    --------
    >>> inc = IncrementalExtrinsics(camera)
    >>> for p, uv in zip(p_world, uv_px):
    ...     result = inc.add(p, uv)       # None until determined
    """

    def __init__(self, camera: Camera, *, forgetting: float = 1.0, fix_focal: bool | None = None,
                 fix_sx: bool = False, pivot: int | str = "auto"):
        self.camera = camera
        self._options = ViewOptions.build(camera, method="linear", fix_focal=fix_focal, fix_sx=fix_sx, pivot=pivot)
        fix_focal, self._focal = self._options.fix_focal, self._options.focal_mm
        if not 0.0 < forgetting <= 1.0:
            raise InputError(f"Expected `forgetting` in (0, 1], got {forgetting!r}")
        self.forgetting = forgetting
        self.fix_focal, self.fix_sx, self.pivot = fix_focal, fix_sx, pivot
        self._p = np.zeros((0, 3))
        self._uv = np.zeros((0, 2))
        self._xy = np.zeros((0, 2))
        self._rls: RecursiveLeastSquares | None = None
        self._kind = None
        self._world_from_plane = None
        self._pivot = None
        self._last: ExtrinsicsResult | None = None

    @property
    def n_points(self) -> int:
        return len(self._p)

    @property
    def system(self) -> str | None:
        """"general" or "coplanar" once started, else None."""
        return self._kind

    def add(self, p_world, uv_px) -> ExtrinsicsResult | None:
        """Add one correspondence.

        Parameters
        ----------
        p_world : array_like, shape (3,)
            World point, mm.
        uv_px : array_like, shape (2,)
            Its observed pixel, px.

        Returns
        -------
        ExtrinsicsResult or None
            None while the points do not yet determine the pose. Its ``method`` is
            "linear-rls" (the linear method, by recursive least squares); its ``warnings``
            say how many points are behind the camera when some are.

        Raises
        ------
        PointsBehindCameraError
            The pose that fits the points puts every one of them behind the camera (the
            point stays added).
        """
        p = check_array(p_world, "p_world", (3,))
        uv = check_array(uv_px, "uv_px", (2,))
        P_all, UV_all = check_correspondences(np.vstack([self._p, p]), np.vstack([self._uv, uv]))
        self._p, self._uv = P_all, UV_all
        self._xy = np.vstack([self._xy, self.camera.pixels_to_image_mm(uv[None])])
        if self._rls is not None and self._kind == "coplanar" and classify_points(P_all) == "general":
            self._rls = None  # the plane was left: restart on the general system
        if self._rls is None:
            self._last = self._start() or self._last
            return self._last
        k = len(P_all) - 1
        pairs = np.column_stack([np.arange(k), np.full(k, k)])
        system = build_system(self._lines(pairs), self._kind, self._pivot)
        self._rls.update_rows(system.A, system.b)
        self._last = self._result()
        return self._last

    def _lines(self, pairs=None):
        p = self._p
        if self._world_from_plane is not None:
            p = apply_transform(invert_transform(self._world_from_plane), p)
        return lines_from_points(p, self._xy, pairs)

    def _start(self) -> ExtrinsicsResult | None:
        n = len(self._p)
        try:
            kind, world_from_plane = prepare_geometry(self._p)
            if kind == "general" and n < 6:
                return None
            # A batch solve checks rank and conditioning and fixes the pivot.
            first = solve_pose(self._p, self._uv, self.camera, self._options)
        except PointsBehindCameraError:
            raise  # more points cannot mend it
        except DegenerateConfigurationError:
            return None
        names = GENERAL_UNKNOWNS if kind == "general" else COPLANAR_UNKNOWNS
        self._kind, self._world_from_plane, self._pivot = kind, world_from_plane, names.index(first.pivot)
        system = build_system(self._lines(), kind, self._pivot)
        self._rls = RecursiveLeastSquares(system.A, system.b, self.forgetting)
        return self._result(recheck_pivot=False)

    def _result(self, recheck_pivot: bool = True) -> ExtrinsicsResult:
        rls = self._rls
        cond = rls.condition_number()
        k = len(rls.x)
        sol = recover(self._kind, self._pivot, rls.x, k if cond < MAX_CONDITION else k - 1, cond, focal_mm=self._focal)
        if recheck_pivot and self.pivot == "auto" and pivot_is_small(sol.R, self._kind, self._pivot):
            # The pivot was fixed from a poorer estimate and is now near 0: restart from a
            # batch solve, which picks a new one (and equals RLS with it, eq 19).
            self._rls = None
            return self._start()
        linear = pose_from_rotation(sol, self._p, self._uv, self._xy, self.camera, self._world_from_plane,
                                    self._options, rls.n_rows)
        return linear_result(linear, self._p, self._uv, self.camera, self._options, method="linear-rls")
