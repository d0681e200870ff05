"""``calib handeye --rig``: a rendered stereo rig on a robot against truth, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calib.handeye.rig_model import load_rig_cameras
from calib.handeye.validation import transform_delta
from calib_synth.rig_cell import make_rig_cell, render_rig_cell
from tests.badinput import EXIT_INPUT, EXIT_USAGE, check_clean_failure, run_calib

IMAGES = ["--images", "left=left-*.png", "--images", "right=right-*.png"]


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """Six stations of a stereo rig on a flange, rendered (the mask pose unknown)."""
    d = tmp_path_factory.mktemp("rigcell")
    render_rig_cell(make_rig_cell(np.random.default_rng(25), 6), str(d), supersample=1)
    return d


def _handeye(*extra):
    return ["handeye", "--rig", "rig.json", "--mask", "mask.yaml", "--robot", "poses.csv", *extra]


@pytest.fixture(scope="module")
def result(cell):
    out = cell / "out.json"
    return run_calib(*_handeye(*IMAGES, "--json", str(out)), cwd=cell), out


def test_rendered_rig_against_truth(cell, result):
    run, out = result
    assert run.returncode == 0, run.stderr
    assert "flange_from_rig =" in run.stdout and "camera right: flange_from_camera" in run.stdout
    data, truth = json.loads(out.read_text()), json.loads((cell / "truth.json").read_text())
    d = transform_delta(np.array(data["flange_from_rig"]), np.array(truth["flange_from_rig"]))
    sd = np.r_[data["uncertainty"]["flange_from_rig"]["rotation_deg"],
               data["uncertainty"]["flange_from_rig"]["position_mm"]]
    assert np.all(np.abs(d) < 5 * sd + np.r_[np.full(3, 0.002), np.full(3, 0.02)])  # render bias allowance
    for cam in data["cameras"]:
        t = np.array(truth["cameras"][cam["name"]]["flange_from_camera"])
        assert np.abs(transform_delta(np.array(cam["flange_from_camera"]), t)[3:]).max() < 0.1
    assert data["n_stations"] == 6 and data["rig"] == "rig.json"


def test_export_gives_each_camera_its_tool(cell, result):
    data = json.loads(result[1].read_text())
    run = run_calib("export", str(result[1]), "--to", "kuka", cwd=cell)
    assert run.returncode == 0, run.stderr
    for k, cam in enumerate(data["cameras"]):
        assert f'TOOL_NAME[{k + 1},]="{cam["name"]}"' in run.stdout
        x = float(run.stdout.split(f"TOOL_DATA[{k + 1}]={{X ")[1].split(",")[0])
        assert abs(x - cam["flange_from_camera"][0][3]) < 1e-9


def test_camera_not_in_the_rig(cell):
    check_clean_failure(_handeye("--images", "middle=left-*.png"), cwd=cell, code=EXIT_USAGE, names="middle",
                        problem="not a camera of the rig")


def test_glob_matching_no_image(cell):
    check_clean_failure(_handeye("--images", "left=nothing-*.png"), cwd=cell, code=EXIT_INPUT,
                        names="nothing-", problem="no file matches")


def test_rig_file_of_the_wrong_kind(cell):
    (cell / "camera.json").write_text(json.dumps({"world_from_camera": np.eye(4).tolist()}))
    args = ["handeye", "--rig", "camera.json", "--mask", "mask.yaml", "--robot", "poses.csv", *IMAGES]
    check_clean_failure(args, cwd=cell, code=EXIT_INPUT, names="camera.json", problem="not a calib rig result")


def test_station_without_a_pose_row(cell):
    rows = (cell / "poses.csv").read_text().splitlines()
    (cell / "few.csv").write_text("\n".join(rows[:-1]) + "\n")
    args = ["handeye", "--rig", "rig.json", "--mask", "mask.yaml", "--robot", "few.csv", *IMAGES]
    check_clean_failure(args, cwd=cell, code=EXIT_INPUT, names="few.csv", problem="no row for station '06'")


def test_camera_and_rig_together(cell):
    check_clean_failure(_handeye("--camera", "x.yaml", *IMAGES), cwd=cell, code=EXIT_USAGE, names="--camera",
                        problem="not both")


def test_images_without_rig(cell):
    args = ["handeye", "--camera", "x.yaml", "--mask", "mask.yaml", "--robot", "poses.csv", *IMAGES]
    check_clean_failure(args, cwd=cell, code=EXIT_USAGE, names="--images", problem="needs --rig")


def test_render_preset_rig_handeye(tmp_path):
    run = run_calib("render", "--preset", "rig-handeye", "--supersample", "1", "--out", "cell", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    d = tmp_path / "cell"
    truth = json.loads((d / "truth.json").read_text())
    rig = load_rig_cameras(d / "rig.json")
    assert rig.names == ("left", "right")
    for c, name in enumerate(rig.names):
        assert np.allclose(rig.rig_from_camera(c), truth["cameras"][name]["rig_from_camera"], atol=1e-12)
    assert len((d / "poses.csv").read_text().splitlines()) == 1 + 12
    assert len(list(d.glob("left-*.png"))) == 12 and 0 < len(list(d.glob("right-*.png"))) < 12
    assert truth["command"].startswith("calib handeye --rig rig.json")
