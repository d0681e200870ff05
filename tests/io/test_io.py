"""Points files and atomic writing."""

import numpy as np
import pytest

from calib import InputError
from calib.io import load_points, save_points, write_atomic


def test_tsai_and_csv_forms_read_the_same(tmp_path):
    p = np.array([[10.0, -20.5, 3.0], [1e-3, 2.5e2, -7.25]])
    uv = np.array([[123.456, 78.9], [-1.5, 600.125]])
    save_points(tmp_path / "a.txt", p, uv, header="two points\nsecond header line")
    (tmp_path / "b.csv").write_text("id,x,y,z,u,v\n" + "\n".join(
        f"{i},{a[0]:.17g},{a[1]:.17g},{a[2]:.17g},{b[0]:.17g},{b[1]:.17g}"
        for i, (a, b) in enumerate(zip(p, uv))) + "\n")
    for name in ("a.txt", "b.csv"):
        p2, uv2 = load_points(tmp_path / name)
        np.testing.assert_array_equal(p2, p)
        np.testing.assert_array_equal(uv2, uv)


def test_bad_token_on_first_line_is_not_taken_for_a_header(tmp_path):
    f = tmp_path / "p.txt"
    f.write_text("abc 1 2 3 4\n")
    with pytest.raises(InputError, match=r"line 1: 'abc' is not a number"):
        load_points(f)


def test_comments_and_commas_in_tsai_format(tmp_path):
    f = tmp_path / "p.txt"
    f.write_text("# header\n1, 2, 3, 4, 5  # trailing comment\n\n6 7 8 9 10\n")
    p, uv = load_points(f)
    np.testing.assert_array_equal(p, [[1, 2, 3], [6, 7, 8]])
    np.testing.assert_array_equal(uv, [[4, 5], [9, 10]])


def test_repeated_pixel_names_both_lines(tmp_path):
    f = tmp_path / "p.txt"
    f.write_text("1 2 3 4 5\n6 7 8 9 10\n11 12 13 4 5\n")
    with pytest.raises(InputError, match=r"line 3: duplicate pixel \[4.0, 5.0\] \(also on line 1\)"):
        load_points(f)


def test_write_atomic_leaves_old_file_on_failure(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")

    class Boom:  # neither text nor bytes: fails while the temporary file is being written
        pass

    with pytest.raises(AttributeError):
        write_atomic(target, Boom())
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_robot_rows_are_matched_to_images_by_path_name_or_stem():
    import pytest

    from calib.errors import InputError
    from calib.io import pose_for_image, poses_for_images

    A, B, C = (np.diag([1.0, 1.0, 1.0, 1.0]) + k for k in (1.0, 2.0, 3.0))
    poses = {"cam/a.png": A, "b.png": B, "c": C}
    assert [k for k, _ in (pose_for_image(p, poses, "poses.csv") for p in ("cam/a.png", "x/b.png", "y/c.jpg"))] \
        == ["cam/a.png", "b.png", "c"]
    got = poses_for_images(["y/c.jpg", "cam/a.png"], poses, "poses.csv")
    assert got[0] is C and got[1] is A
    with pytest.raises(InputError, match=r"poses.csv: no row for image 'd.png'"):
        pose_for_image("d.png", poses, "poses.csv")
    with pytest.raises(InputError, match="both match the row 'b.png'"):
        poses_for_images(["one/b.png", "two/b.png"], poses, "poses.csv")
