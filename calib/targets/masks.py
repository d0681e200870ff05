"""Calibration masks (targets): the mask file and the mask-frame coordinates of every point.

Mask file (YAML)::

    type: circles        # circles | acircles | chessboard | charuco | aruco | apriltag
    rows: 7              # rows of dots / inner corners (charuco: rows of squares; aruco/apriltag: of markers)
    cols: 8              # dots / inner corners per row (charuco: columns of squares; aruco/apriltag: markers)
    spacing_mm: 20.0     # centre-to-centre (acircles: as OpenCV's sample defines it, see below)
    origin_dot: false    # circles only: a larger dot marks the origin (ROS-Industrial "modified circle grid")
    world_from_mask: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]   # optional (hand-eye: the known mask pose)
    flange_from_mask: [[...]]  # optional, eye-to-hand hand-eye: the known mask pose on the flange
    shots:               # optional: image file name -> mask translation in world mm for that shot
      z00.png: [0, 0, 0]
      z20.png: [0, 0, 20]
    # charuco only:
    square_mm: 36.195
    marker_mm: 18.256
    dictionary: DICT_6X6_250
    # aruco / apriltag only (rows: 1, cols: 1 is a single marker):
    marker_mm: 40.0      # side of a marker's black square (the outer edge of its black border)
    separation_mm: 10.0  # gap between neighbouring markers of a grid (optional for a single marker)
    dictionary: DICT_5X5_100   # aruco: an OpenCV name; apriltag: 36h11 | 25h9 | 16h5 (or DICT_APRILTAG_36h11)
    ids: [3, 4, 5, 6]    # optional: the marker ids row by row; default first_id, first_id + 1, ...
    first_id: 0          # optional (not with ids), default 0

Mask-frame coordinates (mm), point k, row r, column c, spacing s:

===========================  ==========================  ===============================================
type                         point k                     p_mask
===========================  ==========================  ===============================================
circles, chessboard          k = r·cols + c              (c·s, r·s, 0)
circles with origin_dot      k = r·cols + c              (c·s, r·s, 0); point 0 is the big dot, x runs
                                                         along the row through it, y away from it; z out
                                                         of the printed face (ROS-Industrial's frame)
acircles                     k = r·cols + c              ((2c + r mod 2)·s, r·s, 0), as OpenCV's
                                                         calibration sample (same-row pitch is 2s)
charuco                      k = ChArUco corner id       ((c+1)·q, (r+1)·q, 0), k = r·(cols−1) + c,
                                                         q = square_mm (OpenCV ≥ 4.6 board frame)
aruco, apriltag              k = 4·m + j, marker         (c·p + a·(j in 1, 2), r·p + a·(j in 2, 3), 0),
                             m = r·cols + c, corner j    a = marker_mm, p = marker_mm + separation_mm
===========================  ==========================  ===============================================

aruco / apriltag layout: marker m = r·cols + c (row r from the top, column c from the
left, as ``cv2.aruco.GridBoard`` lays them out) carries id ``ids[m]`` (default
first_id + m). Its black square spans x in [c·p, c·p + a], y in [r·p, r·p + a]; the
origin is the top-left corner of the black square of marker 0 (the top-left marker
when the printed face is seen upright, that is with its bits read as the dictionary
stores them). Corner j of a marker is OpenCV's: 0 top-left, 1 top-right, 2
bottom-right, 3 bottom-left (clockwise in the image). The point ids of a marker are
therefore 4m .. 4m + 3, and points_mask() lists all rows·cols markers in that order.
A detection gives the markers seen (at least one, 4 corners), their ids fixing the
order from any side.

For every type but origin_dot the frame is OpenCV's: z points into the board, away
from a camera that sees its printed face, so x → y turns clockwise in the image.
The origin_dot frame has z out of the face (x → y anticlockwise in the image).

Which physical point is point 0 (docs/file-formats.md: numbered row by row from the origin):

- origin_dot: the big dot, so any view is unambiguous;
- chessboard with rows + cols odd (e.g. 9×6): the first square, between points
  0, 1, cols and cols+1, is dark; a 180° turn would make it light, so the order
  is unambiguous. With rows + cols even the board looks the same turned by 180°:
  point 0 is then the candidate corner with the smallest u + v (the image's top-left);
- charuco, aruco, apriltag: the marker ids fix the order;
- acircles: with an odd number of rows (as OpenCV's 4×11) the pattern has no 180°
  symmetry and OpenCV's order is kept; an even number of rows is refused;
- circles without origin_dot: symmetric under 180° (and 90° when square): point 0
  is the candidate with the smallest u + v (the image's top-left). Use origin_dot for
  views from all sides.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..checks import brief, check_transform
from ..errors import InputError
from ..io.read import parse_yaml, read_document

TYPES = ("circles", "acircles", "chessboard", "charuco", "aruco", "apriltag")
#: The marker types: a grid of square fiducials, rows × cols of them (1 × 1: a single marker).
MARKER_TYPES = ("aruco", "apriltag")
#: The AprilTag families of type apriltag, as OpenCV names their dictionaries.
APRILTAG_FAMILIES = {"36h11": "DICT_APRILTAG_36h11", "25h9": "DICT_APRILTAG_25h9", "16h5": "DICT_APRILTAG_16h5"}
_KEYS = {"type", "rows", "cols", "spacing_mm", "origin_dot", "world_from_mask", "shots", "square_mm",
         "marker_mm", "dictionary", "name", "flange_from_mask", "separation_mm", "ids", "first_id"}


@dataclass(frozen=True)
class Mask:
    """A calibration target and where it is in the world.

    Attributes
    ----------
    type : str
        "circles", "acircles", "chessboard", "charuco", "aruco" or "apriltag".
    rows, cols : int
        Dots or inner corners per column and per row (charuco: squares; aruco, apriltag: markers).
    spacing_mm : float
        Pitch s of the point grid, mm (charuco: square_mm; aruco, apriltag: the marker
        pitch marker_mm + separation_mm).
    origin_dot : bool
        circles only: a larger dot marks point 0.
    world_from_mask : ndarray, shape (4, 4)
    shots : dict
        Image file name → translation (3,) in world mm of the mask for that shot.
    square_mm, marker_mm : float
        charuco square and marker sides, mm (aruco, apriltag: marker_mm, the black square's side).
    dictionary : str
        charuco, aruco, apriltag: the OpenCV dictionary name, e.g. "DICT_6X6_250", "DICT_APRILTAG_36h11".
    world_from_mask_known : bool
        The file gave ``world_from_mask`` (hand-eye: the paper's known mask pose);
        otherwise it is the identity by default.
    flange_from_mask : ndarray (4, 4) or None
        Eye-to-hand hand-eye: the known pose of the mask on the robot flange, mm.
    separation_mm : float or None
        aruco, apriltag: the gap between neighbouring markers, mm.
    marker_ids : tuple of int or None
        aruco, apriltag: the id of every marker, row by row (module docstring).
    """

    type: str
    rows: int
    cols: int
    spacing_mm: float
    origin_dot: bool = False
    world_from_mask: np.ndarray = field(default_factory=lambda: np.eye(4))
    shots: dict = field(default_factory=dict)
    square_mm: float | None = None
    marker_mm: float | None = None
    dictionary: str | None = None
    world_from_mask_known: bool = False
    flange_from_mask: np.ndarray | None = None
    separation_mm: float | None = None
    marker_ids: tuple | None = None

    def __post_init__(self):
        # a marker mask built in code (not from a file) gets the file's defaults: ids 0, 1, ... and
        # the separation that its pitch spacing_mm implies
        if self.type in MARKER_TYPES:
            if self.marker_ids is None:
                object.__setattr__(self, "marker_ids", tuple(range(self.rows * self.cols)))
            if self.separation_mm is None:
                object.__setattr__(self, "separation_mm", float(self.spacing_mm - self.marker_mm))
            # an AprilTag family given as in a mask file ("36h11") names its OpenCV dictionary
            if self.type == "apriltag" and self.dictionary in APRILTAG_FAMILIES:
                object.__setattr__(self, "dictionary", APRILTAG_FAMILIES[self.dictionary])

    @property
    def n_points(self) -> int:
        """Number of model points (charuco: inner corners; aruco, apriltag: 4 per marker)."""
        if self.type == "charuco":
            return (self.rows - 1) * (self.cols - 1)
        if self.type in MARKER_TYPES:
            return 4 * self.rows * self.cols
        return self.rows * self.cols

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's patternSize (points per row, rows); charuco: (squaresX, squaresY)."""
        return (self.cols, self.rows)

    def describe(self) -> str:
        """E.g. "chessboard 9x6 (cols x rows)"."""
        if self.type in MARKER_TYPES:
            family = self.dictionary.removeprefix("DICT_APRILTAG_") if self.type == "apriltag" else self.dictionary
            if self.rows * self.cols == 1:
                return f"{self.type} {family} marker id {self.marker_ids[0]}"
            return f"{self.type} {family} {self.cols}x{self.rows} (markers: cols x rows)"
        extra = " with origin dot" if self.origin_dot else ""
        what = "squares" if self.type == "charuco" else "points"
        return f"{self.type} {self.cols}x{self.rows}{extra} ({what}: cols x rows)"

    def points_mask(self) -> np.ndarray:
        """Mask-frame coordinates of every point, shape (n_points, 3), mm (module docstring)."""
        if self.type == "charuco":
            return self.charuco_board().getChessboardCorners().astype(float).reshape(-1, 3)
        if self.type in MARKER_TYPES:
            r, c = np.divmod(np.arange(self.rows * self.cols), self.cols)
            a, p = self.marker_mm, self.spacing_mm
            corner = np.array([[0, 0], [a, 0], [a, a], [0, a]], float)  # OpenCV's order: clockwise from top-left
            xy = (np.column_stack([c * p, r * p])[:, None, :] + corner[None]).reshape(-1, 2)
            return np.column_stack([xy, np.zeros(len(xy))])
        r, c = np.divmod(np.arange(self.rows * self.cols), self.cols)
        s = self.spacing_mm
        if self.type == "acircles":
            return np.column_stack([(2 * c + r % 2) * s, r * s, np.zeros(len(r))]).astype(float)
        return np.column_stack([c * s, r * s, np.zeros(len(r))]).astype(float)

    def charuco_board(self):
        """The cv2.aruco.CharucoBoard of a charuco mask."""
        if self.type != "charuco":
            raise InputError(f"a {self.type} mask has no ChArUco board")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_mm, self.marker_mm, dictionary)

    def marker_dictionary(self):
        """The cv2.aruco.Dictionary of a charuco, aruco or apriltag mask."""
        if self.dictionary is None:
            raise InputError(f"a {self.type} mask has no marker dictionary")
        if not isinstance(getattr(cv2.aruco, str(self.dictionary), None), int):
            raise InputError(f"unknown marker dictionary {brief(self.dictionary)} (an OpenCV name such as "
                             "DICT_5X5_100, "
                             f"or for apriltag one of {', '.join(APRILTAG_FAMILIES)})")
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def marker_board(self):
        """The cv2.aruco.Board of an aruco or apriltag mask: the layout of ``cv2.aruco.GridBoard``
        (which refuses a zero separation, so a single marker could not be one), with the
        object points of :meth:`points_mask`, marker by marker."""
        if self.type not in MARKER_TYPES:
            raise InputError(f"a {self.type} mask has no marker board")
        corners = self.points_mask().astype(np.float32).reshape(-1, 4, 3)
        return cv2.aruco.Board(list(corners), self.marker_dictionary(), np.array(self.marker_ids, np.int32))

    def shot_offset(self, image_path: str) -> np.ndarray | None:
        """World translation (3,) of the mask for this image, or None when it is not a shot."""
        name = os.path.basename(image_path)
        for key in (image_path, name):
            if key in self.shots:
                return self.shots[key]
        return None

    def world_points(self, p_mask: np.ndarray, offset_mm=None) -> np.ndarray:
        """World coordinates (N, 3) of mask points (N, 3), shifted by a shot's offset."""
        p = p_mask @ self.world_from_mask[:3, :3].T + self.world_from_mask[:3, 3]
        return p if offset_mm is None else p + offset_mm


def load_mask(path: str | os.PathLike) -> Mask:
    """Read a mask file (module docstring).

    Raises
    ------
    InputError
        Missing or unreadable file, bad YAML, unknown type or key, missing or invalid
        values; the message names the file.
    """
    path = os.fspath(path)
    source = f"mask file {path}"
    text = read_document(path, source)
    data = parse_yaml(text, source)
    if not isinstance(data, dict):
        raise InputError("expected a YAML mapping of mask keys" if text.strip() else "the file is empty", source)
    try:
        return mask_from_dict(data)
    except InputError as exc:
        raise exc.with_source(source) from None


def mask_from_dict(data: dict) -> Mask:
    """Build a :class:`Mask` from a mask-file mapping."""
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise InputError(f"unknown key {brief(unknown[0])} (allowed: {', '.join(sorted(_KEYS))})")
    kind = data.get("type")
    if kind not in TYPES:
        raise InputError(f"unknown mask type {brief(kind)}: expected one of {', '.join(TYPES)}")
    rows, cols = (_int(data.get(k), k, 1 if kind in MARKER_TYPES else 2) for k in ("rows", "cols"))
    origin_dot = data.get("origin_dot", False)
    if not isinstance(origin_dot, bool):
        raise InputError(f"`origin_dot` must be true or false, got {brief(origin_dot)}")
    if origin_dot and kind != "circles":
        raise InputError(f"`origin_dot` applies to type circles only, not {kind}")
    extra = {}
    if kind == "charuco":
        for k in ("square_mm", "marker_mm"):
            extra[k] = _positive(data.get(k), k)
        if extra["marker_mm"] >= extra["square_mm"]:
            raise InputError("`marker_mm` must be smaller than `square_mm`")
        name = data.get("dictionary", "DICT_6X6_250")
        if not (isinstance(name, str) and name.startswith("DICT_") and hasattr(cv2.aruco, name)):
            raise InputError(f"unknown ArUco `dictionary` {brief(name)} (e.g. DICT_6X6_250)")
        extra["dictionary"] = name
        spacing = extra["square_mm"]
        if data.get("spacing_mm") is not None and _positive(data["spacing_mm"], "spacing_mm") != spacing:
            raise InputError("for charuco the pitch is `square_mm`: omit `spacing_mm` or make it equal")
    elif kind in MARKER_TYPES:
        extra = _marker_keys(data, kind, rows, cols)
        spacing = extra["marker_mm"] + extra["separation_mm"]
        if data.get("spacing_mm") is not None and _positive(data["spacing_mm"], "spacing_mm") != spacing:
            raise InputError(f"for {kind} the pitch is `marker_mm` + `separation_mm`: omit `spacing_mm` or make "
                             "it equal")
    else:
        spacing = _positive(data.get("spacing_mm"), "spacing_mm")
        if kind == "acircles" and rows % 2 == 0:
            raise InputError(f"acircles needs an odd number of rows (got {rows}): with an even number the "
                             "pattern looks the same turned by 180°, so its points could not be told apart")
    if data.get("world_from_mask") is None:
        T = np.eye(4)
    else:
        T = check_transform(data["world_from_mask"], "world_from_mask")
    shots = data.get("shots") or {}
    if not isinstance(shots, dict):
        raise InputError("`shots` must map image file names to [x, y, z] translations in mm")
    parsed = {}
    for name, t in shots.items():
        try:
            v = np.array(t, dtype=float)
        except (TypeError, ValueError):
            v = np.zeros(0)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise InputError(f"shot {brief(name)}: expected a translation [x, y, z] in mm, got {brief(t)}")
        parsed[str(name)] = v
    if data.get("flange_from_mask") is not None:
        extra["flange_from_mask"] = check_transform(data["flange_from_mask"], "flange_from_mask")
    return Mask(kind, rows, cols, spacing, origin_dot, T, parsed, world_from_mask_known=data.get("world_from_mask")
                is not None, **extra)


def _marker_keys(data: dict, kind: str, rows: int, cols: int) -> dict:
    """marker_mm, separation_mm, dictionary and marker_ids of an aruco or apriltag mask file."""
    if data.get("square_mm") is not None:
        raise InputError(f"`square_mm` applies to charuco, not {kind}: a marker's size is `marker_mm`")
    out = {"marker_mm": _positive(data.get("marker_mm"), "marker_mm")}
    n = rows * cols
    if data.get("separation_mm") is None and n > 1:
        raise InputError(f"missing key 'separation_mm' (the gap between the markers of a {cols}x{rows} grid)")
    sep = data.get("separation_mm", 0.0) or 0.0
    if isinstance(sep, bool) or not isinstance(sep, (int, float)) or not np.isfinite(sep) or sep < 0 \
            or (n > 1 and sep <= 0):
        raise InputError(f"`separation_mm` must be a number > 0, got {brief(data.get('separation_mm'))}")
    out["separation_mm"] = float(sep)
    name = data.get("dictionary")
    if kind == "apriltag":
        name = "36h11" if name is None else name
        dict_name = APRILTAG_FAMILIES.get(name) if isinstance(name, str) else None
        if dict_name is None and isinstance(name, str) and name.upper().startswith("DICT_APRILTAG_"):
            dict_name = APRILTAG_FAMILIES.get(name[len("DICT_APRILTAG_"):].lower())
        if dict_name is None:
            raise InputError(f"unknown AprilTag family `dictionary` {brief(name)} (expected one of "
                             f"{', '.join(APRILTAG_FAMILIES)})")
    else:
        if name is None:
            raise InputError("missing key 'dictionary' (an OpenCV ArUco dictionary, e.g. DICT_5X5_100)")
        dict_name = name if isinstance(name, str) and name.startswith("DICT_") and hasattr(cv2.aruco, name) \
            else None
        if dict_name is None:
            raise InputError(f"unknown ArUco `dictionary` {brief(name)} (e.g. DICT_4X4_50, DICT_5X5_100, "
                             "DICT_ARUCO_ORIGINAL)")
        if dict_name.upper().startswith("DICT_APRILTAG_"):
            raise InputError(f"`dictionary` {name} is an AprilTag family: use type apriltag")
    out["dictionary"] = dict_name
    size = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dict_name)).bytesList.shape[0]
    ids, first = data.get("ids"), data.get("first_id")
    if ids is not None and first is not None:
        raise InputError("give `ids` or `first_id`, not both")
    if ids is None:
        first = 0 if first is None else first
        if isinstance(first, bool) or not isinstance(first, int) or first < 0:
            raise InputError(f"`first_id` must be an integer ≥ 0, got {brief(first)}")
        if first + n > size:
            raise InputError(f"`first_id` {first} + {n} markers runs past the {size} ids of {dict_name} "
                             f"(ids 0..{size - 1})")
        ids = list(range(first, first + n))
    if not isinstance(ids, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in ids):
        raise InputError(f"`ids` must be a list of integer marker ids, got {brief(ids)}")
    if len(ids) != n:
        raise InputError(f"`ids` lists {len(ids)} ids but rows x cols = {rows}x{cols} makes {n} markers")
    bad = [i for i in ids if not 0 <= i < size]
    if bad:
        raise InputError(f"`ids`: marker id {bad[0]} is not in {dict_name} (ids 0..{size - 1})")
    if len(set(ids)) != n:
        twice = next(i for i in ids if ids.count(i) > 1)
        raise InputError(f"`ids`: marker id {twice} is listed twice")
    out["marker_ids"] = tuple(int(i) for i in ids)
    return out


def _int(v, name, minimum):
    if v is None:
        raise InputError(f"missing key '{name}'")
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise InputError(f"`{name}` must be an integer ≥ {minimum}, got {brief(v)}")
    return v


def _positive(v, name):
    if v is None:
        raise InputError(f"missing key '{name}'")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
        raise InputError(f"`{name}` must be a number > 0, got {brief(v)}")
    return float(v)
