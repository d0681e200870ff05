"""Paper 1's pose methods and angles in calib's one vocabulary: the default method ``refined``
(the exact model; the name ``iterated`` of before it is refused), the fallback to ``linear``, the z-y-x
Euler angles ``euler_zyx_deg: {tilt, swing, spin}`` of ref_from_body, the split of calib.slit
into modules, and the ``calib slit`` help texts that are the ``cmd_*`` docstrings.

Truths are independent: exact synthetic measurements of known poses (calib_synth.slit), and
scipy's Euler angles of the returned matrix.
"""

from __future__ import annotations

import inspect
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib.slit
from calib.cli import slit as cli_slit
from calib.errors import InputError
from calib.slit import EULER_ZYX_NAMES, METHODS, SlitSetup, estimate_pose_3d, paper_example_setup
from calib.transforms import make_transform, matrix_from_euler_zyx, rotation_angle_deg
from calib_synth.slit import car_body_scene, measure, random_scene

SAMPLES = Path(__file__).resolve().parents[2] / "samples" / "slit"
FIG6 = ["--setup", str(SAMPLES / "fig6_setup.yaml"), "--measurements", str(SAMPLES / "fig6_measurements.csv")]


def run_cli(argv, capsys):
    """``calib ARGV`` in-process. Returns (exit code, stdout, stderr)."""
    from calib.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # --help
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def motions(scene, rng, n: int, max_deg: float, max_fraction: float) -> list:
    """``n`` known poses ref_from_body, angles up to ``max_deg`` and translations up to
    ``max_fraction`` of the body size."""
    return [make_transform(matrix_from_euler_zyx(*np.radians(rng.uniform(-max_deg, max_deg, 3))),
                           rng.uniform(-max_fraction, max_fraction, 3) * scene.size_mm) for _ in range(n)]


# -- the default method: refined --------------------------------------------------------------------

@pytest.mark.parametrize("scene_name", ["car", "random"])
def test_the_default_method_is_refined_and_exact_on_noise_free_data(scene_name):
    """On exact measurements the default recovers the truth to rounding error (1e-16 relative
    seen; asserted 1e-13), where the paper's linear solution is off by the linearisation error."""
    rng = np.random.default_rng(7)
    scene = car_body_scene() if scene_name == "car" else random_scene(rng, 5, 300.0)
    setup = scene.setup()
    for T in motions(scene, rng, 8, 10.0, 0.1):
        P = measure(scene, T)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the default warns about nothing
            pose = setup.estimate(P)
            same = estimate_pose_3d(scene.planes, scene.lines, P)
        assert pose.method == same.method == "refined" and pose.converged and pose.iterations >= 2
        assert np.radians(rotation_angle_deg(pose.ref_from_body[:3, :3], T[:3, :3])) < 1e-13
        assert np.abs(pose.ref_from_body[:3, 3] - T[:3, 3]).max() < 1e-13 * scene.size_mm
        assert np.allclose(same.ref_from_body, pose.ref_from_body, rtol=0, atol=1e-12 * scene.size_mm)
        assert pose.rms_mm < 1e-12 * scene.size_mm
        linear = setup.estimate(P, "linear")
        assert linear.method == "linear" and linear.iterations == 0
        assert rotation_angle_deg(linear.ref_from_body[:3, :3], T[:3, :3]) > 1e-4  # what refined removes


def test_refined_falls_back_to_linear_with_a_warning_when_it_does_not_converge():
    scene = car_body_scene()
    setup = scene.setup()
    P = measure(scene, motions(scene, np.random.default_rng(3), 1, 10.0, 0.1)[0])
    linear = setup.estimate(P, "linear")
    pose = setup.estimate(P, max_iterations=1)  # one Gauss-Newton step does not reach the tolerance
    assert pose.method == "linear" and not pose.converged and pose.iterations == 1
    assert np.array_equal(pose.ref_from_body, linear.ref_from_body) and pose.rms_mm == linear.rms_mm
    assert any("did not converge in 1 steps: the linear solution" in w for w in pose.warnings)
    assert "method linear (u = A+ v, eq 63; the refinement did not converge)" in pose.summary()
    assert pose.to_dict()["method"] == "linear" and pose.to_dict()["converged"] is False


def test_refined_falls_back_where_gauss_newton_diverges():
    """Motions so large that the linear start is far off: wherever refined does not converge,
    the result is exactly the linear one, so the default works wherever linear does."""
    scene = car_body_scene()
    setup = scene.setup()
    seen = {"refined": 0, "linear": 0}
    for T in motions(scene, np.random.default_rng(0), 40, 60.0, 0.3):
        P = measure(scene, T)
        pose, linear = setup.estimate(P), setup.estimate(P, "linear")
        seen[pose.method] += 1
        if pose.method == "linear":
            assert np.array_equal(pose.ref_from_body, linear.ref_from_body) and pose.warnings
        else:
            assert rotation_angle_deg(pose.ref_from_body[:3, :3], T[:3, :3]) < 1e-9
    assert seen["refined"] > 0 and seen["linear"] > 0


def test_the_cli_default_is_refined(capsys):
    code, out, err = run_cli(["slit", "pose", *FIG6, "--json", "-"], capsys)
    data = json.loads(out)
    assert code == 0 and err == "" and data["method"] == "refined" and data["converged"] is True
    truth = json.loads((SAMPLES / "truth.json").read_text())["fig6"]["ref_from_body"]
    assert np.allclose(data["ref_from_body"], truth, atol=1e-6)  # the sample file has 6 decimals
    code, out, err = run_cli(["slit", "pose", *FIG6, "--method", "linear", "--json", "-"], capsys)
    assert code == 0 and err == "" and json.loads(out)["method"] == "linear"


# -- iterated, the exact model's name before refined, is refused -------------------------------------

def test_iterated_is_refused():
    scene = car_body_scene()
    P = measure(scene, motions(scene, np.random.default_rng(5), 1, 5.0, 0.05)[0])
    with pytest.raises(InputError, match="Expected `method` to be one of linear, refined, got 'iterated'"):
        scene.setup().estimate(P, "iterated")
    with pytest.raises(InputError, match="Expected `method` to be one of linear, refined, got 'iterated'"):
        estimate_pose_3d(scene.planes, scene.lines, P, "iterated")
    assert METHODS == ("linear", "refined")


@pytest.mark.parametrize("command", [["pose"], ["correct-path", "--path", SAMPLES / "fig6_path.csv", "--out", "-"]])
def test_the_cli_refuses_iterated(capsys, command):
    code, out, err = run_cli(["slit", command[0], *FIG6, *command[1:], "--method", "iterated"], capsys)
    assert code == 2 and out == ""
    assert "argument --method: invalid choice: 'iterated' (choose from" in err


# -- the z-y-x Euler angles: tilt, swing, spin -------------------------------------------------------

@pytest.mark.parametrize("method", ["refined", "linear"])
def test_euler_zyx_deg_are_the_zyx_angles_of_ref_from_body(method):
    """R = Rz(tilt) Ry(swing) Rx(spin): scipy's intrinsic "ZYX" angles of the returned matrix."""
    scene = car_body_scene()
    setup = scene.setup()
    for T in motions(scene, np.random.default_rng(11), 5, 8.0, 0.05):
        pose = setup.estimate(measure(scene, T), method)
        want = Rotation.from_matrix(pose.ref_from_body[:3, :3]).as_euler("ZYX", degrees=True)
        got = pose.euler_zyx_deg
        assert list(got) == list(EULER_ZYX_NAMES) == ["tilt", "swing", "spin"]
        assert np.allclose([got["tilt"], got["swing"], got["spin"]], want, rtol=0, atol=1e-10)
        # the paper's alpha, beta, gamma (A's columns) are the same angles, for both methods
        assert np.allclose(np.degrees(pose.euler_zyx), want, rtol=0, atol=1e-10)
        d = pose.to_dict()["euler_zyx_deg"]
        assert [d[k] for k in ("tilt", "swing", "spin")] == [got["tilt"], got["swing"], got["spin"]]
        assert list(d) == list(EULER_ZYX_NAMES)  # tilt, swing, spin only
        text = pose.summary()
        assert f"euler z-y-x deg: tilt {got['tilt']:.6f}  swing {got['swing']:.6f}  spin {got['spin']:.6f}" in text


def test_euler_zyx_deg_of_a_large_rotation_is_in_the_principal_range():
    """A pose whose angle parameters leave the principal range still reports the z-y-x angles
    of its matrix (scipy's), swing within ±90°."""
    setup = paper_example_setup(100.0)
    pose = setup.estimate(setup.points_nominal)
    T = make_transform(matrix_from_euler_zyx(np.radians(200.0), np.radians(100.0), np.radians(-30.0)), [1, 2, 3])
    moved = type(pose)(**{**vars(pose), "ref_from_body": T})
    want = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX", degrees=True)
    got = moved.euler_zyx_deg
    assert np.allclose([got["tilt"], got["swing"], got["spin"]], want, atol=1e-9) and abs(got["swing"]) <= 90


def test_the_cli_json_angles_against_scipy(capsys):
    code, out, _ = run_cli(["slit", "pose", "--setup", SAMPLES / "car_setup.yaml", "--measurements",
                            SAMPLES / "car_measurements_yz.csv", "--json", "-"], capsys)
    data = json.loads(out)
    want = Rotation.from_matrix(np.array(data["ref_from_body"])[:3, :3]).as_euler("ZYX", degrees=True)
    e = data["euler_zyx_deg"]
    assert code == 0 and np.allclose([e["tilt"], e["swing"], e["spin"]], want, rtol=0, atol=1e-10)
    assert list(e) == ["tilt", "swing", "spin"]
    assert list(data["noise_gain"]) == ["tilt_deg_per_mm", "swing_deg_per_mm", "spin_deg_per_mm",
                                        "dx_mm_per_mm", "dy_mm_per_mm", "dz_mm_per_mm"]


# -- the modules and the help texts ------------------------------------------------------------------

def test_every_public_name_is_importable_from_calib_slit():
    names = calib.slit.__all__
    assert len(names) == len(set(names)) and all(hasattr(calib.slit, n) for n in names)
    assert SlitSetup.__module__ == "calib.slit.pose3d"
    assert cli_slit.example_data is calib.slit.example_data  # the report is library code


@pytest.mark.parametrize("name, func", [("example", cli_slit.cmd_example), ("pose", cli_slit.cmd_pose),
                                        ("correct-path", cli_slit.cmd_correct_path)])
def test_the_subcommand_help_is_the_cmd_docstring(name, func, capsys):
    doc = inspect.getdoc(func)
    code, out, _ = run_cli(["slit", name, "--help"], capsys)
    assert code == 0 and doc in out  # the whole docstring is the description, as written
    assert out.index(doc) < out.index("options:") < out.index("examples:\n  calib slit " + name)
    code, out, _ = run_cli(["slit", "--help"], capsys)
    first = doc.splitlines()[0].rstrip(".")
    assert code == 0 and " ".join(first.split()) in " ".join(out.split())  # the one-line help in the list


def test_the_slit_help_is_the_module_docstring(capsys):
    code, out, _ = run_cli(["slit", "--help"], capsys)
    assert code == 0 and cli_slit.__doc__.strip() in out
