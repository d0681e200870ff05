"""The bad-input corpus, part 1: the harness checks itself on cases that failed cleanly before.

Further parts (``test_bad_input_*.py``) hold the cases of each area: outputs, robot poses,
camera files, defaults. Each case runs ``calib`` as a subprocess through
:func:`badinput.check_clean_failure`.
"""

from __future__ import annotations

from pathlib import Path

from badinput import EXIT_DEGENERATE, EXIT_INPUT, check_clean_failure

TESTS = Path(__file__).resolve().parents[1]
NCC = TESTS / "data" / "NCC_CD.DAT"
CAMERA = TESTS.parent / "samples" / "camera_star1.yaml"


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


def test_missing_points_file(tmp_path):
    camera = _copy(CAMERA, tmp_path / "camera.yaml")
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", tmp_path / "nope.txt", "--json", out],
                        cwd=tmp_path, code=EXIT_INPUT, names="nope.txt", problem="cannot read",
                        inputs=[camera], outputs=[out])


def test_three_collinear_points(tmp_path):
    camera = _copy(CAMERA, tmp_path / "camera.yaml")
    points = tmp_path / "three.txt"
    points.write_text("\n".join(NCC.read_text().splitlines()[:3]) + "\n")
    out = tmp_path / "out.json"
    check_clean_failure(["extrinsics", "--camera", camera, "--points", points, "--json", out],
                        cwd=tmp_path, code=EXIT_DEGENERATE, names=points, problem="collinear",
                        inputs=[camera, points], outputs=[out])
