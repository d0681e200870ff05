"""The options of one view's solve (:class:`ViewOptions`), built and checked once by
:func:`calib.extrinsics.solve_extrinsics` (or :meth:`ViewOptions.build`) and passed down to
the plain solve (:mod:`.pose`) and to MSAC (:mod:`.robust`), with the one choice of whether
f is kept (:func:`focal_choice`).
"""

from __future__ import annotations

from typing import NamedTuple

from ..camera.intrinsics import Camera
from ..camera.projection import check_estimate
from ..errors import InputError

__all__ = ["METHODS", "START_LINES_PER_POINT", "ViewOptions", "focal_choice"]

METHODS = ("linear", "refined")
#: Lines per point of the linear step that starts method="refined" (``pairs`` default):
#: Levenberg–Marquardt reaches the same minimum from it as from all pairs, in as many
#: steps (measured on the speed scene: 2.12 against 2.07 evaluations with 12 per point).
START_LINES_PER_POINT = 4


class ViewOptions(NamedTuple):
    """How one view is solved, checked (:meth:`build`); immutable (a named tuple: it is built
    on every solve, and a tuple costs a fraction of a frozen dataclass's microseconds).

    Attributes
    ----------
    method : {"linear", "refined"}
    fix_focal : bool
        Whether f is kept from the camera, as :func:`focal_choice` decided it.
    fix_sx : bool
        S_x kept from the camera file (as given).
    pivot : "auto", "r22" or int
    estimate : tuple of str
        The intrinsics the refinement estimates besides f (checked names of
        :data:`calib.camera.projection.ESTIMABLE`; () for the linear method).
    pixel_sigma : float or None
    pairs : "all", "sparse", int or None
        The point pairs of the line system: START_LINES_PER_POINT by default for "refined";
        None for the linear method's default, which depends on the number of points
        (:func:`calib.extrinsics.lines.default_pairs`, resolved where the points are).
    robust : bool
    threshold_px : float or None
        MSAC's inlier threshold, px (None: derived from the data).
    focal_mm : float or None
        The focal length the line system holds: ``camera.focal_mm`` when f is kept, else None.
    """

    method: str
    fix_focal: bool
    fix_sx: bool = False
    pivot: int | str = "auto"
    estimate: tuple = ()
    pixel_sigma: float | None = None
    pairs: str | int | None = None
    robust: bool = False
    threshold_px: float | None = None
    focal_mm: float | None = None

    @classmethod
    def build(cls, camera: Camera, *, method: str = "refined", fix_focal: bool | None = None, fix_sx: bool = False,
              pivot: int | str = "auto", estimate=(), pixel_sigma: float | None = None, pairs: str | int | None = None,
              robust: bool = False, threshold_px: float | None = None) -> ViewOptions:
        """The options of :func:`calib.extrinsics.solve_extrinsics` (its keywords, with
        ``threshold_px`` for its ``ransac_threshold_px``), checked against the camera.

        Raises
        ------
        InputError
            ``camera`` not a Camera, an unknown method, fix_focal with "f" in estimate or
            without a focal length in the camera, ``estimate`` with the linear method or an
            unknown name in it, a threshold not above 0.
        """
        fix_focal, rest = focal_choice(camera, fix_focal, estimate)
        if method not in METHODS:
            raise InputError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
        if fix_focal and camera.focal_mm is None:
            raise InputError("fix_focal needs a focal length in the camera file (focal_mm)")
        if method == "linear" and rest:
            raise InputError("`estimate` needs method='refined'")
        if threshold_px is not None and not threshold_px > 0:
            raise InputError(f"Expected `threshold_px` > 0, got {threshold_px!r}")
        if pairs is None and method == "refined":
            pairs = START_LINES_PER_POINT
        return cls(method, fix_focal, bool(fix_sx), pivot, check_estimate(rest, camera) if rest else (),
                   pixel_sigma, pairs, bool(robust), threshold_px, camera.focal_mm if fix_focal else None)

    @property
    def linear_fix_sx(self) -> bool:
        """Whether the linear stage holds S_x at the camera's value: when told to, and under the
        refinement unless it estimates S_x (the refinement holds it there; the start's
        translation and MSAC's hypotheses use it too)."""
        return self.fix_sx or (self.method == "refined" and "sx" not in self.estimate)

    def replace(self, **changes) -> ViewOptions:
        """A copy with ``changes`` (unchecked: for the solver's own variants, e.g. MSAC's linear
        solves of its minimal sets)."""
        return self._replace(**changes)


def focal_choice(camera: Camera, fix_focal: bool | None, estimate) -> tuple[bool, tuple]:
    """Whether f is kept, and ``estimate`` without "f" (the other estimated parameters).

    f follows the camera unless told otherwise (:attr:`Camera.focal_is_calibrated`): an
    ``opencv`` camera matrix is a calibration, kept; a ``tsai`` camera's ``focal_mm`` is a
    nominal start, estimated. ``fix_focal`` True or False, or "f" in ``estimate``,
    override it.

    Parameters
    ----------
    camera : Camera
    fix_focal : bool or None
    estimate : iterable of str, or a comma-separated str, or None

    Returns
    -------
    fix_focal : bool
    rest : tuple of str
        ``estimate`` without "f".

    Raises
    ------
    InputError
        ``fix_focal=True`` together with "f" in ``estimate``; ``camera`` not a Camera.
    """
    if not isinstance(camera, Camera):
        raise InputError(f"Expected `camera` to be a calib.Camera (see calib.load_camera), got {type(camera).__name__}")
    if isinstance(estimate, str):
        estimate = [e.strip() for e in estimate.split(",") if e.strip()]
    estimate = () if estimate is None else tuple(estimate)
    rest = tuple(e for e in estimate if e != "f")
    if len(rest) < len(estimate):
        if fix_focal:
            raise InputError("fix_focal=True and estimate 'f' contradict each other: give one of them")
        return False, rest
    if fix_focal is None:
        return camera.focal_is_calibrated, rest
    return bool(fix_focal), rest
