"""Rotation, focal length and S_x from line correspondences (paper 2, eq 9).

The line constraint ``r_wᵀ M N' = 0`` with ``N' = (D, E, F)`` and
``M = R diag(k, 1, 1/f)`` (k = S_x / S_x assumed) is linear in the nine entries of
M. Written in the column-major order of eq 9 they are::

    m = (r11, r21, r31, r12, r22, r32, r13/f, r23/f, r33/f)
    row = [lD, mD, nD, lE, mE, nE, lF, mF, nF]

Eq 9 fixes the scale by dividing by r22 (the *pivot*) and solves the remaining
8 unknowns ``q`` by least squares. r22 is a poor pivot when it is near zero (a
camera rolled by about 90°; Willson's coplanar data has r22 = 0.06), so with
``pivot="auto"`` the pivot stays r22 unless |r22| is below 0.3 times the largest
rotation entry, in which case the largest entry is used. ``pivot="r22"`` is the
paper's method exactly.

A planar target (z = 0 in its own frame) has n = 0 on every line: q3, q5, q8
drop out and the system has rank 5 in the six unknowns
``(r11, r21, r12, r22, r13/f, r23/f)``. That reduced system is solved
instead, and the rest of R follows from orthonormality, as in Tsai's coplanar
method.

The M line equations are never held at once: :func:`accumulate_system` folds them block by
block into the triangular factor of their QR factorisation (the square root of the normal
matrix), on which the pivot, the rank and condition number checks and the solution run
(:func:`rotation_from_points`, :func:`rotation_from_lines`). The memory is that of one block.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import DegenerateConfigurationError, InputError
from ..transforms import nearest_rotation
from .lines import BLOCK_PAIRS, LineCorrespondences, lines_from_points, pair_blocks

#: Relative singular-value threshold below which the line system is rank deficient;
#: equivalently the largest condition number (after column equilibration) accepted.
MAX_CONDITION = 1e10
#: Smallest angle between the mask plane and the image plane (deg) at which a
#: coplanar view can still tell f from depth.
MIN_TILT_DEG = 0.5
#: With pivot="auto", r22 is kept unless |r22| is below this fraction of the largest
#: rotation entry among the unknowns.
AUTO_PIVOT_RATIO = 0.3

# Names of the homogeneous unknowns, column-major vec(M) as in eq 9.
GENERAL_UNKNOWNS = ("r11", "r21", "r31", "r12", "r22", "r32", "r13/f", "r23/f", "r33/f")
COPLANAR_UNKNOWNS = ("r11", "r21", "r12", "r22", "r13/f", "r23/f")
_ROTATION_ENTRIES = {"general": (0, 1, 2, 3, 4, 5), "coplanar": (0, 1, 2, 3)}
# (row, column) in R of those unknowns
_ENTRY_INDEX = {"general": ((0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)),
                "coplanar": ((0, 0), (1, 0), (0, 1), (1, 1))}
_R22 = {"general": 4, "coplanar": 3}
_OTHER_COLUMNS = {(n, p): np.array([k for k in range(n) if k != p]) for n in (6, 9) for p in range(n)}


@dataclass
class LinearSystem:
    """The pivoted system ``A q = b`` of eq 9 (or its coplanar reduction).

    Attributes
    ----------
    kind : str
        "general" (8 unknowns) or "coplanar" (5 unknowns).
    A : ndarray, shape (M, 8) or (M, 5)
    b : ndarray, shape (M,)
    pivot : int
        Index, in :data:`GENERAL_UNKNOWNS` or :data:`COPLANAR_UNKNOWNS`, of the
        homogeneous unknown that was set to 1 (the paper's r22 is index 4 / 3).
    n_equations : int or None
        Line equations the system stands for: ``len(A)``, unless it was compressed
        (``build_system(..., compress=True)``), when A and b are the rows of the
        triangular factor of the equations (at most 9) with the same least-squares
        solution, rank and condition number.
    """

    kind: str
    A: np.ndarray
    b: np.ndarray
    pivot: int
    n_equations: int | None = None

    def __post_init__(self):
        if self.n_equations is None:
            self.n_equations = len(self.A)

    @property
    def unknowns(self) -> tuple:
        names = GENERAL_UNKNOWNS if self.kind == "general" else COPLANAR_UNKNOWNS
        return tuple(f"{n}/{names[self.pivot]}" for i, n in enumerate(names) if i != self.pivot)



@dataclass
class RotationSolution:
    """Result of the line solver.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        Rotation of world_from_camera (paper 2, eq 10: p_w = R p_s + p).
        For a coplanar system, ``candidates`` holds the two-fold ambiguity.
    focal_mm : float
        Effective focal length, mm (the fixed one where f was fixed).
    sx_ratio : float
        Measured S_x over the S_x used to convert the pixels (1 where fixed or
        not observable).
    kind : str
        "general" or "coplanar".
    rank, condition_number : int, float
        Of the column-equilibrated system.
    pivot : str
        Name of the unknown the system was divided by (paper: r22).
    candidates : list of ndarray (3, 3)
        All rotations consistent with the lines (two for a coplanar target).
    """

    R: np.ndarray
    focal_mm: float
    sx_ratio: float
    kind: str
    rank: int
    condition_number: float
    pivot: str
    candidates: list = field(default_factory=list)


def build_system(lines: LineCorrespondences, kind: str, pivot: int | str = "auto", *,
                 compress: bool = False) -> LinearSystem:
    """Form eq 9 (``kind="general"``) or its coplanar reduction from lines.

    Parameters
    ----------
    lines : LineCorrespondences
        For ``"coplanar"`` the world directions must have n = 0 (a plane frame).
    kind : {"general", "coplanar"}
    pivot : int, "auto" or "r22"
        Which homogeneous unknown to set to 1 (see the module docstring).
    compress : bool
        Replace the M equations ``H`` (M × 9 or 6) by the upper-triangular ``R`` of
        ``H = Q R`` (one Householder QR): since Q has orthonormal columns, ``H`` and ``R``
        have the same column norms, singular values and least-squares solutions, so
        every later step (the pivot, the rank and condition number, the solution) runs
        on a 9 × 9 matrix. The result's ``n_equations`` is still M.

    Returns
    -------
    LinearSystem
    """
    H = system_matrix(lines, kind)
    m = len(H)
    if compress and m > H.shape[1]:
        H = _triangular_factor(H)
    return pivoted_system(H, m, kind, pivot)


def pivoted_system(H: np.ndarray, m: int, kind: str, pivot: int | str = "auto") -> LinearSystem:
    """The system ``A q = b`` of the homogeneous rows H (M × 9 or 6, or their triangular factor
    standing for m equations) with the pivot's column moved to the right-hand side."""
    pivot = _auto_pivot(H, kind) if pivot == "auto" else resolve_pivot(pivot, kind)
    return LinearSystem(kind, H[:, _OTHER_COLUMNS[H.shape[1], pivot]], -H[:, pivot], int(pivot), m)


def accumulate_system(blocks, kind: str) -> tuple[np.ndarray, int, np.ndarray | None]:
    """The line system of eq 9 (or its coplanar reduction) folded block by block.

    Each block's rows ``H_b`` (:func:`system_matrix`) are stacked under the triangular factor of
    the blocks before and factorised again (:func:`fold_rows`): the result is the triangular
    factor R of all M rows (RᵀR = HᵀH, the normal matrix, with the same singular values and
    least-squares solutions as H), without ever holding more than one block. With a single block
    of more than 9 (6) rows it is exactly :func:`build_system`'s ``compress=True`` factor.

    Parameters
    ----------
    blocks : iterable of LineCorrespondences
    kind : {"general", "coplanar"}

    Returns
    -------
    R : ndarray, shape (≤ 9, 9) or (≤ 6, 6); the rows themselves when there are no more than 9 (6)
    n_lines : int
        M, the line equations R stands for.
    gram : ndarray (3, 3) or None
        ``Σ dᵀd`` of the world directions d (M, 3) for ``kind="general"``; None for coplanar.
    """
    T, m, gram = None, 0, None
    for lines in blocks:
        H = system_matrix(lines, kind)
        T = fold_rows(T, H)
        m += len(H)
        if kind == "general":
            d = lines.directions_world
            g = d.T @ d
            gram = g if gram is None else gram + g
    if T is None:
        T = np.zeros((0, 9 if kind == "general" else 6))
    elif len(T) > T.shape[1]:
        T = _triangular_factor(T)
    return T, m, gram


def fold_rows(T: np.ndarray | None, X: np.ndarray) -> np.ndarray:
    """Rows with the least-squares content of ``[T; X]``: X itself when T is None, else the
    triangular factor of the stack (one Householder QR, :func:`_triangular_factor`)."""
    return X if T is None else _triangular_factor(np.vstack([T, X]))


def system_matrix(lines: LineCorrespondences, kind: str) -> np.ndarray:
    """The homogeneous rows ``[lD, mD, nD, lE, mE, nE, lF, mF, nF]`` of eq 9 (M, 9), or
    ``[lD, mD, lE, mE, lF, mF]`` (M, 6) for a plane frame; Fortran-ordered."""
    if kind not in ("general", "coplanar"):
        raise InputError(f"unknown system kind {kind!r}")
    d = lines.directions_world.T if kind == "general" else lines.directions_world[:, :2].T
    k, m = d.shape
    # row of H = kron(line, direction): H[:, k a + b] = line_a direction_b
    HT = np.empty((3, k, m))
    np.multiply(lines.lines_image.T[:, None, :], d[None, :, :], out=HT)
    return HT.reshape(3 * k, m).T


def _triangular_factor(H: np.ndarray) -> np.ndarray:
    """R (n, n) of the QR factorisation of H (M × n, M ≥ n), by LAPACK's dgeqrf.

    Through scipy's wrapper when scipy.linalg is loaded already (about 15 µs at M = 600, n = 9),
    else numpy's (about 25 µs): importing scipy.linalg for it would add 0.1 s to a command's
    start-up. Both run LAPACK's dgeqrf on the same matrix (tests/extrinsics: the same R to
    rounding)."""
    lapack = sys.modules.get("scipy.linalg.lapack")
    if lapack is None:
        return np.linalg.qr(H, mode="r")
    qr, _, _, info = lapack.dgeqrf(np.asfortranarray(H), overwrite_a=True)
    if info != 0:  # pragma: no cover - LAPACK argument error
        raise np.linalg.LinAlgError(f"dgeqrf failed (info {info})")
    n = H.shape[1]
    return np.triu(qr[:n])


def _column_norms(A: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->j", A, A))


def resolve_pivot(pivot: int | str, kind: str) -> int:
    """Index of a pivot given as "r22", another rotation-entry name such as "r12"
    (as reported in ``Result.pivot``), or an index into the unknowns of ``kind``."""
    names = GENERAL_UNKNOWNS if kind == "general" else COPLANAR_UNKNOWNS
    allowed = _ROTATION_ENTRIES[kind]
    if isinstance(pivot, str) and pivot in names:
        pivot = names.index(pivot)
    if isinstance(pivot, (int, np.integer)) and not isinstance(pivot, bool) and pivot in allowed:
        return int(pivot)
    raise InputError(f"Expected `pivot` to be 'auto' or one of {', '.join(names[i] for i in allowed)} "
                     f"for the {kind} system, got {pivot!r}")


def _auto_pivot(H: np.ndarray, kind: str) -> int:
    """r22 unless it is small against the largest rotation entry of the homogeneous solution."""
    scale = _column_norms(H)
    if not scale.all():
        scale[scale == 0] = 1.0
    h = cv2.SVDecomp(H / scale)[2][-1] / scale  # right singular vector of the smallest singular value
    entries = np.abs(h[:len(_ROTATION_ENTRIES[kind])])  # the rotation entries come first
    r22 = _R22[kind]
    return r22 if entries[r22] >= AUTO_PIVOT_RATIO * entries.max() else int(np.argmax(entries))


def pivot_is_small(R: np.ndarray, kind: str, pivot: int) -> bool:
    """Whether the rotation entry used as pivot is below AUTO_PIVOT_RATIO of the largest
    rotation entry among the unknowns of ``kind`` (R in the system's frame)."""
    entries = np.abs([R[ij] for ij in _ENTRY_INDEX[kind]])
    return bool(entries[pivot] < AUTO_PIVOT_RATIO * entries.max())


def analyse_system(A: np.ndarray) -> tuple[int, float]:
    """Numerical rank and condition number of A after scaling its columns to unit norm.

    Returns
    -------
    rank : int
        Singular values above ``s_max / MAX_CONDITION``.
    condition_number : float
        ``s_max / s_min`` (inf when singular).
    """
    scale = np.linalg.norm(A, axis=0)
    if np.any(scale == 0):
        return int(np.count_nonzero(scale)), float("inf")
    return _rank_and_condition(np.linalg.svd(A / scale, compute_uv=False))


def _rank_and_condition(s: np.ndarray) -> tuple[int, float]:
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    rank = len(s) if cond < MAX_CONDITION else int(np.sum(s > s[0] / MAX_CONDITION))
    return rank, cond


def solve_system(system: LinearSystem, what: str = "") -> tuple[np.ndarray, int, float]:
    """Least-squares solution of ``A q = b`` with rank and conditioning checks (eq 19).

    One SVD of the column-equilibrated A gives the rank, the condition number and the
    solution (``q = V diag(1/s) Uᵀ b``, rescaled; as lstsq for a full-rank A).

    Raises
    ------
    DegenerateConfigurationError
        Rank below the number of unknowns, or condition number above MAX_CONDITION.
    """
    k = system.A.shape[1]
    if system.n_equations < k:
        raise DegenerateConfigurationError(
            f"{system.n_equations} line equations for the {k}-unknown {system.kind} system{what}: at least {k} "
            "are needed", rank=system.n_equations)
    scale = _column_norms(system.A)
    if not scale.all():
        rank, cond = int(np.count_nonzero(scale)), float("inf")
    else:
        sv, U, Vt = cv2.SVDecomp(system.A / scale)  # OpenCV's: the same numbers, a fraction of numpy's call cost
        sv = sv.ravel()
        rank, cond = _rank_and_condition(sv)
    if rank < k:
        raise DegenerateConfigurationError(
            f"the {k}-unknown {system.kind} line system has rank {rank} < {k} "
            f"(condition number {cond:.3g}){what}", rank=rank, condition_number=cond)
    q = (Vt.T @ ((U.T @ system.b) / sv)) / scale
    return q, rank, cond


def recover_general(m: np.ndarray, *, focal_mm: float | None = None) -> tuple[np.ndarray, float, float]:
    """R, f and the S_x ratio from the homogeneous unknowns of eq 9.

    Columns of M = s R diag(k, 1, 1/f) are c1 = s k r1, c2 = s r2, c3 = s r3 / f, so
    k = |c1| / |c2| and f = |c2| / |c3|. The sign of s is fixed by
    det R = +1, and the column-normalised matrix is projected onto the nearest
    rotation.

    Parameters
    ----------
    m : ndarray, shape (9,)
        (r11, r21, r31, r12, r22, r32, r13/f, r23/f, r33/f), any common scale.
    focal_mm : float, optional
        Known f, reported instead of the estimate.

    Returns
    -------
    R : ndarray, shape (3, 3)
    focal_mm : float
    sx_ratio : float
    """
    M = m.reshape(3, 3, order="F")
    norms = _column_norms(M)
    R0 = M / norms
    if cv2.determinant(R0) < 0:
        R0 = -R0
    f = norms[1] / norms[2] if focal_mm is None else focal_mm
    return nearest_rotation(R0), float(f), float(norms[0] / norms[1])


def recover_coplanar(m: np.ndarray, *, focal_mm: float | None = None) -> tuple[list, float]:
    """The two rotations and f from the coplanar unknowns (plane frame, z = 0).

    B = [[m11, m12], [m21, m22]] is s times the upper-left 2×2 block C of R. The
    block of a rotation has singular values 1 and |r33|, so |s| = σ1(B) (this is
    Tsai's identity ``r22² = (S − √(S² − 4Δ²)) / (2Δ²)`` for the scale), and the
    angle between mask and image plane is arccos(σ2/σ1). The third column follows
    from the row norms and the orthogonality of rows 1 and 2, which give f² by least
    squares. s and −s give R and Rz(π)·R, which fit the lines equally well.

    Parameters
    ----------
    m : ndarray, shape (6,)
        (r11, r21, r12, r22, r13/f, r23/f), any common scale.
    focal_mm : float, optional
        Known f; required when the mask is nearly parallel to the image plane.

    Returns
    -------
    candidates : list of two ndarray (3, 3)
    focal_mm : float

    Raises
    ------
    DegenerateConfigurationError
        f unknown and the mask within MIN_TILT_DEG of parallel to the image plane.
    """
    B = np.array([[m[0], m[2]], [m[1], m[3]]])
    sv = np.linalg.svd(B, compute_uv=False)
    s = sv[0]
    C = B / s
    h = np.array([m[4], m[5]]) / s  # (r13, r23) / f
    if focal_mm is None:
        tilt_deg = np.degrees(np.arccos(np.clip(sv[1] / sv[0], 0.0, 1.0)))
        u1, u2 = C
        a = np.array([h[0] ** 2, h[1] ** 2, h[0] * h[1]])
        rhs = np.array([1 - u1 @ u1, 1 - u2 @ u2, -(u1 @ u2)])
        f2 = float(a @ rhs / (a @ a)) if a @ a > 0 else 0.0
        if tilt_deg < MIN_TILT_DEG or not f2 > 0:
            raise DegenerateConfigurationError(
                f"the mask is within {tilt_deg:.2g}° of parallel to the image plane, so f and the distance "
                "cannot be told apart: fix the focal length (--fix-focal / fix_focal=True with focal_mm in the "
                "camera file), tilt the mask, or add points off its plane")
        focal_mm = float(np.sqrt(f2))
    rows = np.column_stack([C, focal_mm * h])
    R = nearest_rotation(np.vstack([rows, np.cross(rows[0], rows[1])]))
    flip = np.diag([-1.0, -1.0, 1.0])
    return [R, flip @ R], float(focal_mm)


def rotation_from_lines(lines: LineCorrespondences, kind: str, *, focal_mm: float | None = None,
                        pivot: int | str = "auto", what: str = "") -> RotationSolution:
    """Solve eq 9 (or the coplanar reduction) and recover R, f and S_x.

    Parameters
    ----------
    lines : LineCorrespondences
        Image lines in undistorted image-plane mm. For ``"coplanar"`` the world
        directions must be given in a plane frame (n = 0).
    kind : {"general", "coplanar"}
    focal_mm : float, optional
        Known f (fixed); otherwise f is estimated.
    pivot : int, "auto" or "r22"
    what : str
        Text appended to error messages (e.g. which points).

    Returns
    -------
    RotationSolution
    """
    def blocks():
        for s in range(0, max(len(lines), 1), BLOCK_PAIRS):
            yield LineCorrespondences(lines.directions_world[s:s + BLOCK_PAIRS], lines.lines_image[s:s + BLOCK_PAIRS])

    return _rotation_from_blocks(blocks, kind, focal_mm=focal_mm, pivot=pivot, what=what)[0]


def rotation_from_points(p: np.ndarray, xy_mm: np.ndarray, kind: str, pairs: str | int = "all", *,
                         focal_mm: float | None = None, pivot: int | str = "auto", what: str = "",
                         block: int = BLOCK_PAIRS) -> tuple[RotationSolution, int]:
    """:func:`rotation_from_lines` on the lines through pairs of points, built and folded into the
    system block by block (:func:`calib.extrinsics.lines.pair_blocks`, :func:`accumulate_system`):
    the memory is O(N + block) whatever the number of pairs.

    Parameters
    ----------
    p : ndarray, shape (N, 3)
        The points, world mm (for ``"coplanar"`` in a plane frame, z = 0).
    xy_mm : ndarray, shape (N, 2)
        Their undistorted image-plane coordinates, mm.
    kind : {"general", "coplanar"}
    pairs : "all", "sparse" or int
        As :func:`calib.extrinsics.lines.choose_pairs`.
    focal_mm, pivot, what
        As :func:`rotation_from_lines`.
    block : int
        Pairs per block.

    Returns
    -------
    RotationSolution, and the number of lines.
    """
    def blocks():
        return (lines_from_points(p, xy_mm, b) for b in pair_blocks(len(p), pairs, block))

    return _rotation_from_blocks(blocks, kind, focal_mm=focal_mm, pivot=pivot, what=what)


def _rotation_from_blocks(blocks, kind: str, *, focal_mm: float | None, pivot: int | str,
                          what: str) -> tuple[RotationSolution, int]:
    """The solve of :func:`rotation_from_lines` from ``blocks()``, an iterator of
    LineCorrespondences (called a second time only for a nearly flat set of directions)."""
    if kind not in ("general", "coplanar"):
        raise InputError(f"unknown system kind {kind!r}")
    T, m, gram = accumulate_system(blocks(), kind)
    if kind == "general":
        _check_directions_span_3d(gram, m, blocks)
    system = pivoted_system(T, m, kind, pivot)
    q, rank, cond = solve_system(system, what)
    return recover(system.kind, system.pivot, q, rank, cond, focal_mm=focal_mm), m


def recover(kind: str, pivot: int, q: np.ndarray, rank: int, cond: float, *,
            focal_mm: float | None = None) -> RotationSolution:
    """RotationSolution from the solution ``q`` of a pivoted system (batch or RLS)."""
    m = np.concatenate([q[:pivot], [1.0], q[pivot:]])
    names = GENERAL_UNKNOWNS if kind == "general" else COPLANAR_UNKNOWNS
    if kind == "general":
        R, f, ratio = recover_general(m, focal_mm=focal_mm)
        candidates = [R]
    else:
        candidates, f = recover_coplanar(m, focal_mm=focal_mm)
        R, ratio = candidates[0], 1.0
    return RotationSolution(R, f, ratio, kind, rank, cond, names[pivot], candidates)


def _check_directions_span_3d(gram: np.ndarray, m: int, blocks) -> None:
    """Raise when every world line direction is parallel to one plane (rank ≤ 7).

    The test is on the singular values of the (M, 3) directions; those of a well-spread
    set are told apart from their 3 × 3 Gram matrix ``gram`` alone (its eigenvalues are the
    squared singular values, to 1e-16 of the largest), and only a set within 1e-8 of flat is
    decided by the SVD of all M directions (of the ``blocks()`` of lines; several blocks are
    folded into their triangular factor, which has the same singular values and vectors)."""
    if m >= 3:
        w = cv2.eigen(gram)[1].ravel()  # descending
        if w[2] > 1e-8 * w[0]:
            return
    d = None
    for lines in blocks():
        d = fold_rows(d, lines.directions_world)
    _, s, Vt = np.linalg.svd(d, full_matrices=False)
    if len(s) < 3 or s[-1] <= 1e-9 * s[0]:
        normal = Vt[-1] if len(s) == 3 else np.cross(*Vt[:2]) if len(s) == 2 else np.full(3, np.nan)
        raise DegenerateConfigurationError(
            "all world line directions are parallel to one plane (normal "
            f"{np.array2string(normal, precision=3, separator=', ')}), which leaves the 8-unknown system "
            "with rank ≤ 7: add lines that leave that plane, or give a planar target as points so that the "
            "coplanar solver is used", rank=7)
