"""Mask-frame coordinates of every mask type (calib.masks docstring table) and the mask file."""

import numpy as np
import pytest

from calib.errors import InputError
from calib.targets.masks import Mask, load_mask, mask_from_dict

# -- points_mask against the docstring table, written out -------------------------------

def test_chessboard_points_row_by_row():
    # rows 3, cols 4, s 7.5: k = r*cols + c at (c s, r s, 0)
    m = Mask("chessboard", rows=3, cols=4, spacing_mm=7.5)
    expected = np.array([
        [0.0, 0.0, 0], [7.5, 0.0, 0], [15.0, 0.0, 0], [22.5, 0.0, 0],
        [0.0, 7.5, 0], [7.5, 7.5, 0], [15.0, 7.5, 0], [22.5, 7.5, 0],
        [0.0, 15.0, 0], [7.5, 15.0, 0], [15.0, 15.0, 0], [22.5, 15.0, 0],
    ])
    np.testing.assert_array_equal(m.points_mask(), expected)
    assert m.n_points == 12
    assert m.pattern_size == (4, 3)  # OpenCV's (points per row, rows)
    assert m.points_mask().dtype == float


def test_circles_points_row_by_row():
    m = Mask("circles", rows=2, cols=3, spacing_mm=10.0)
    expected = np.array([[0, 0, 0], [10, 0, 0], [20, 0, 0],
                         [0, 10, 0], [10, 10, 0], [20, 10, 0]], dtype=float)
    np.testing.assert_array_equal(m.points_mask(), expected)
    assert m.n_points == 6


def test_origin_dot_points_same_grid_point0_at_origin():
    m = Mask("circles", rows=3, cols=2, spacing_mm=25.4, origin_dot=True)
    expected = np.array([[0, 0, 0], [25.4, 0, 0],
                         [0, 25.4, 0], [25.4, 25.4, 0],
                         [0, 50.8, 0], [25.4, 50.8, 0]])
    np.testing.assert_allclose(m.points_mask(), expected, rtol=0, atol=1e-12)
    assert m.n_points == 6
    assert "origin dot" in m.describe()


def test_acircles_points_odd_rows_shifted_by_s():
    # ((2c + r mod 2) s, r s, 0); same-row pitch 2s
    m = Mask("acircles", rows=3, cols=2, spacing_mm=5.0)
    expected = np.array([[0, 0, 0], [10, 0, 0],
                         [5, 5, 0], [15, 5, 0],
                         [0, 10, 0], [10, 10, 0]], dtype=float)
    np.testing.assert_array_equal(m.points_mask(), expected)
    assert m.n_points == 6
    # the OpenCV sample layout: 4 x 11
    big = Mask("acircles", rows=11, cols=4, spacing_mm=10.0).points_mask()
    assert big.shape == (44, 3)
    np.testing.assert_array_equal(big[5], [(2 * 1 + 1) * 10, 10, 0])      # r 1, c 1
    np.testing.assert_array_equal(big[43], [(2 * 3 + 0) * 10, 100, 0])    # r 10, c 3


def test_charuco_points_are_inner_corners_by_id():
    # squares rows 3 x cols 4, q = 10: (rows-1)(cols-1) = 6 corners, k = r (cols-1) + c at ((c+1)q, (r+1)q, 0)
    m = Mask("charuco", rows=3, cols=4, spacing_mm=10.0, square_mm=10.0, marker_mm=7.0, dictionary="DICT_6X6_250")
    expected = np.array([[10, 10, 0], [20, 10, 0], [30, 10, 0],
                         [10, 20, 0], [20, 20, 0], [30, 20, 0]], dtype=float)
    np.testing.assert_allclose(m.points_mask(), expected, rtol=0, atol=1e-9)
    assert m.n_points == 6
    assert m.pattern_size == (4, 3)
    assert "squares" in m.describe()


def test_charuco_bigger_board_formula():
    m = Mask("charuco", rows=7, cols=5, spacing_mm=30.0, square_mm=30.0, marker_mm=22.0, dictionary="DICT_6X6_250")
    p = m.points_mask()
    assert p.shape == (24, 3) and m.n_points == 24
    k = np.arange(24)
    r, c = np.divmod(k, 4)
    np.testing.assert_allclose(p, np.column_stack([(c + 1) * 30.0, (r + 1) * 30.0, np.zeros(24)]), atol=1e-9)


def test_charuco_board_of_non_charuco_mask_is_an_input_error():
    with pytest.raises(InputError, match="circles mask has no ChArUco board"):
        Mask("circles", 3, 4, 10.0).charuco_board()


def test_describe_names_cols_by_rows():
    assert Mask("chessboard", 6, 9, 25.0).describe() == "chessboard 9x6 (points: cols x rows)"


# -- world points and shots ----------------------------------------------------------------

def test_world_points_apply_world_from_mask_then_shot_offset():
    # world_from_mask: 90 deg about z, then translation (100, 200, 300)
    T = np.array([[0.0, -1, 0, 100], [1, 0, 0, 200], [0, 0, 1, 300], [0, 0, 0, 1]])
    m = Mask("circles", rows=2, cols=3, spacing_mm=10.0, world_from_mask=T)
    p = m.points_mask()
    # (x, y, z) -> (-y + 100, x + 200, z + 300)
    expected = np.array([[100, 200, 300], [100, 210, 300], [100, 220, 300],
                         [90, 200, 300], [90, 210, 300], [90, 220, 300]], dtype=float)
    np.testing.assert_allclose(m.world_points(p), expected, atol=1e-12)
    np.testing.assert_allclose(m.world_points(p, np.array([1.0, -2.0, 20.0])), expected + [1, -2, 20], atol=1e-12)
    # a subset of points keeps its rows
    np.testing.assert_allclose(m.world_points(p[[4]]), expected[[4]], atol=1e-12)


def test_shot_offset_by_file_name_or_full_path():
    m = Mask("circles", 2, 3, 10.0, shots={"z20.png": np.array([0, 0, 20.0]), "/data/z40.png": np.array([0, 0, 40.0])})
    np.testing.assert_array_equal(m.shot_offset("/some/where/z20.png"), [0, 0, 20])
    np.testing.assert_array_equal(m.shot_offset("z20.png"), [0, 0, 20])
    np.testing.assert_array_equal(m.shot_offset("/data/z40.png"), [0, 0, 40])
    assert m.shot_offset("/some/where/z00.png") is None


# -- load_mask -------------------------------------------------------------------------------

def _write(tmp_path, text, name="mask.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_load_full_circles_mask_file(tmp_path):
    path = _write(tmp_path, """\
type: circles
rows: 7
cols: 8
spacing_mm: 20.0
world_from_mask: [[1,0,0,5],[0,1,0,6],[0,0,1,7],[0,0,0,1]]
shots:
  z00.png: [0, 0, 0]
  z20.png: [0, 0, 20]
  z40.png: [0.5, 0, 40]
""")
    m = load_mask(path)
    assert (m.type, m.rows, m.cols, m.spacing_mm, m.origin_dot) == ("circles", 7, 8, 20.0, False)
    assert m.n_points == 56
    np.testing.assert_array_equal(m.world_from_mask[:3, 3], [5, 6, 7])
    assert list(m.shots) == ["z00.png", "z20.png", "z40.png"]
    np.testing.assert_array_equal(m.shots["z40.png"], [0.5, 0, 40])
    np.testing.assert_allclose(m.world_points(m.points_mask()[[9]], m.shot_offset("x/z20.png")), [[25, 26, 27]])


def test_load_origin_dot_and_acircles_and_chessboard(tmp_path):
    m = load_mask(_write(tmp_path, "type: circles\nrows: 10\ncols: 10\nspacing_mm: 25.4\norigin_dot: true\n"))
    assert m.origin_dot and m.n_points == 100
    m = load_mask(_write(tmp_path, "type: acircles\nrows: 11\ncols: 4\nspacing_mm: 10\n"))
    assert m.type == "acircles" and m.spacing_mm == 10.0 and isinstance(m.spacing_mm, float)
    m = load_mask(_write(tmp_path, "type: chessboard\nrows: 6\ncols: 9\nspacing_mm: 25\n"))
    assert m.pattern_size == (9, 6) and m.shots == {} and np.array_equal(m.world_from_mask, np.eye(4))


def test_load_charuco_defaults(tmp_path):
    m = load_mask(_write(tmp_path, "type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 22\n"))
    assert m.dictionary == "DICT_6X6_250"
    assert m.square_mm == 30.0 and m.marker_mm == 22.0 and m.spacing_mm == 30.0
    assert m.n_points == 24


@pytest.mark.parametrize("text, message", [
    ("type: hexagons\nrows: 3\ncols: 4\nspacing_mm: 5\n", "unknown mask type 'hexagons'"),
    ("type: circles\ncols: 4\nspacing_mm: 5\n", "missing key 'rows'"),
    ("type: circles\nrows: 1\ncols: 4\nspacing_mm: 5\n", "`rows` must be an integer ≥ 2, got 1"),
    ("type: circles\nrows: 3\ncols: 2.5\nspacing_mm: 5\n", "`cols` must be an integer ≥ 2, got 2.5"),
    ("type: circles\nrows: 3\ncols: 4\nspacing_mm: -5\n", "`spacing_mm` must be a number > 0, got -5"),
    ("type: circles\nrows: 3\ncols: 4\n", "missing key 'spacing_mm'"),
    ("type: circles\nrows: 3\ncols: 4\nspacing_mm: 5\ncolour: red\n", "unknown key 'colour'"),
    ("type: chessboard\nrows: 3\ncols: 4\nspacing_mm: 5\norigin_dot: true\n",
     "`origin_dot` applies to type circles only, not chessboard"),
    ("type: circles\nrows: 3\ncols: 4\nspacing_mm: 5\norigin_dot: 1\n", "`origin_dot` must be true or false"),
    ("type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 30\n", "`marker_mm` must be smaller than `square_mm`"),
    ("type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 31\n", "`marker_mm` must be smaller than `square_mm`"),
    ("type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\n", "missing key 'marker_mm'"),
    ("type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 22\ndictionary: DICT_7X7_9999\n",
     "unknown ArUco `dictionary` 'DICT_7X7_9999'"),
    ("type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 22\ndictionary: getPredefinedDictionary\n",
     "unknown ArUco `dictionary`"),
    ("type: circles\nrows: 3\ncols: 4\nspacing_mm: 5\nshots:\n  z00.png: [0, 0, 0]\n  z20.png: [0, 20]\n",
     "shot 'z20.png': expected a translation [x, y, z] in mm, got [0, 20]"),
    ("type: circles\nrows: 3\ncols: 4\nspacing_mm: 5\nshots: [1, 2, 3]\n", "`shots` must map image file names"),
    ("type: circles\nrows: 3\ncols: 4\nspacing_mm: 5\nworld_from_mask: [[1,0,0,0],[0,1,0,0],[0,0,-1,0],[0,0,0,1]]\n",
     "det = -1"),
    ("", "the file is empty"),
    ("\n   \n", "the file is empty"),
    ("# only a comment\n", "expected a YAML mapping of mask keys"),
    ("- circles\n- 3\n", "expected a YAML mapping of mask keys"),
    ("type: [circles\n", "not valid YAML"),
], ids=["unknown-type", "missing-rows", "rows-1", "cols-float", "negative-spacing", "missing-spacing", "unknown-key",
        "origin-dot-chessboard", "origin-dot-not-bool", "marker-equal-square", "marker-bigger", "missing-marker",
        "unknown-dictionary", "dictionary-not-a-dict-name", "shot-2-numbers", "shots-list", "mirrored-world-from-mask",
        "empty", "blank", "comment-only", "yaml-list", "bad-yaml"])
def test_load_mask_errors_name_the_file(tmp_path, text, message):
    path = _write(tmp_path, text, "my mask.yaml")
    with pytest.raises(InputError) as info:
        load_mask(path)
    msg = str(info.value)
    assert msg.startswith(f"mask file {path}: "), msg
    assert message in msg, msg
    assert info.value.source == f"mask file {path}"


def test_load_missing_mask_file_names_it(tmp_path):
    path = tmp_path / "nowhere" / "mask.yaml"
    with pytest.raises(InputError) as info:
        load_mask(path)
    assert str(info.value) == f"mask file {path}: cannot read: No such file or directory"


def test_load_mask_accepts_str_and_pathlike(tmp_path):
    path = _write(tmp_path, "type: circles\nrows: 3\ncols: 4\nspacing_mm: 5\n")
    a, b = load_mask(str(path)), load_mask(path)
    assert (a.type, a.rows, a.cols, a.spacing_mm) == (b.type, b.rows, b.cols, b.spacing_mm) == ("circles", 3, 4, 5.0)


# -- cases that once failed ------------------------------------------------------------------

def test_charuco_negative_spacing_is_rejected(tmp_path):
    path = _write(tmp_path, "type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 22\nspacing_mm: -5\n")
    with pytest.raises(InputError, match="spacing_mm"):
        load_mask(path)


def test_charuco_non_numeric_spacing_is_an_input_error(tmp_path):
    path = _write(tmp_path, "type: charuco\nrows: 7\ncols: 5\nsquare_mm: 30\nmarker_mm: 22\nspacing_mm: abc\n")
    with pytest.raises(InputError) as info:
        load_mask(path)
    assert str(path) in str(info.value)


def test_charuco_spacing_disagreeing_with_square_is_not_kept():
    data = dict(type="charuco", rows=7, cols=5, square_mm=30, marker_mm=22, spacing_mm=10)
    with pytest.raises(InputError, match="square_mm"):
        mask_from_dict(data)
    assert mask_from_dict({**data, "spacing_mm": 30}).spacing_mm == 30.0


def test_acircles_with_even_rows_is_refused():
    with pytest.raises(InputError, match="odd number of rows"):
        mask_from_dict(dict(type="acircles", rows=10, cols=4, spacing_mm=10))
