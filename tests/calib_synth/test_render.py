"""calib_synth presets and renders (`calib render`): truth, determinism, detection accuracy,
and end-to-end recovery."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA, willson_log

import calib
from calib.extrinsics import solve_views
from calib.io import load_points
from calib.targets import detect_all
from calib.transforms import rotation_angle_deg
from calib_synth.presets import PRESETS, exact_points, load_truth, render_dataset
from calib_synth.render import render_view

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name, dat, log",
                         [("tsai-ncc", "NCC_CD.DAT", "NCCAL.LOG"), ("tsai-cc", "CC_CD.DAT", "CCAL.LOG")])
def test_presets_reproduce_willsons_data_within_his_noise(name, dat, log):
    """The preset's exact pixels against Willson's DAT: his generator's printed
    'distorted image plane error' (mean and max) is the noise he added."""
    p_dat, uv_dat = load_points(DATA / dat)
    stated = willson_log(log)["generation"]
    p_all = np.vstack([pw for _, pw, _ in exact_points(PRESETS[name])])
    uv_all = np.vstack([uv for _, _, uv in exact_points(PRESETS[name])])
    assert len(p_all) == len(p_dat)
    # match each DAT point to the preset's point with the same world coordinates
    index = {tuple(np.round(p, 6)): k for k, p in enumerate(p_all)}
    order = np.array([index[tuple(np.round(p, 6))] for p in p_dat])
    err = np.linalg.norm(uv_all[order] - uv_dat, axis=1)
    text = (DATA / log).read_text().split("undistorted image plane error")[0]
    mean_px = float(text.rsplit("mean = ", 1)[1].split(",")[0])
    max_px = float(text.rsplit("max = ", 1)[1].split()[0])
    assert err.mean() == pytest.approx(mean_px, abs=2e-6)
    assert err.max() == pytest.approx(max_px, abs=2e-6)
    assert PRESETS[name].camera.focal_mm == stated["f"]


@pytest.fixture(scope="module")
def ncc(tmp_path_factory):
    out = tmp_path_factory.mktemp("ncc")
    render_dataset(PRESETS["tsai-ncc"], str(out), seed=5)
    return out


def test_render_is_deterministic_and_seeded(ncc, tmp_path):
    again = tmp_path / "again"
    again.mkdir()
    render_dataset(PRESETS["tsai-ncc"], str(again), seed=5)
    for f in ncc.iterdir():
        assert (again / f.name).read_bytes() == f.read_bytes(), f.name
    other = tmp_path / "other"
    other.mkdir()
    render_dataset(PRESETS["tsai-ncc"], str(other), seed=6)
    assert (other / "z00.png").read_bytes() != (ncc / "z00.png").read_bytes()


def test_truth_json_round_trips(ncc):
    truth = load_truth(ncc / "truth.json")
    p = PRESETS["tsai-ncc"]
    np.testing.assert_allclose(truth["world_from_camera"], np.linalg.inv(p.camera_from_world), atol=1e-12)
    assert truth["focal_length_mm"] == 70.0 and truth["sx"] == 1.0 and truth["kappa1"] == -6e-4
    for (_name, im), (ids, pw, uv) in zip(truth["images"].items(), exact_points(p)):
        np.testing.assert_array_equal(im["ids"], ids)
        np.testing.assert_array_equal(im["p_world"], pw)
        np.testing.assert_array_equal(im["uv_px"], uv)  # JSON floats round-trip exactly
    p_file, uv_file = load_points(ncc / "points.txt")
    np.testing.assert_array_equal(uv_file, np.vstack([im["uv_px"] for im in truth["images"].values()]))
    cam = calib.load_camera(ncc / "camera.yaml")
    assert (cam.focal_mm, cam.kappa1, cam.cx, cam.cy) == (70.0, -6e-4, 262.0, 212.0)
    mask = calib.load_mask(ncc / "mask.yaml")
    assert mask.origin_dot and set(mask.shots) == {"z00.png", "z20.png", "z40.png"}


def test_detection_recovers_the_exact_projected_centres(ncc):
    """Rendered (blur 0.7 px, noise 2 grey levels, vignetting, κ1) then detected by OpenCV:
    dot centres within 0.08 px of the exact projections of the dot centres (the projected
    dot's centroid differs from its centre's projection by the ellipse bias)."""
    truth = load_truth(ncc / "truth.json")
    mask = calib.load_mask(ncc / "mask.yaml")
    for name, im in truth["images"].items():
        det = calib.detect_file(str(ncc / name), mask)
        err = np.linalg.norm(det.uv_px - im["uv_px"][det.ids], axis=1)
        np.testing.assert_array_equal(det.ids, np.arange(100))
        assert err.max() < 0.08, (name, err.max())  # measured 0.036 (mean 0.015)


def test_noise_free_render_detection_accuracy():
    """Without blur, noise or vignetting the error is the renderer's and the ellipse bias."""
    p = PRESETS["tsai-ncc"]
    camera_from_mask = p.camera_from_world @ p.mask.world_from_mask
    image, uv = render_view(p.mask, p.camera, camera_from_mask, p.image_size, supersample=8, background=60)
    det = calib.detect(image, p.mask)
    assert np.linalg.norm(det.uv_px - uv, axis=1).max() < 0.05  # measured 0.032


@pytest.mark.parametrize("name", ["tsai-ncc", "tsai-cc"])
def test_end_to_end_recovery_through_the_cli(name, tmp_path):
    out = tmp_path / name
    subprocess.run([sys.executable, "-m", "calib.cli", "render", "--preset", name, "--out", str(out)],
                   check=True, capture_output=True, cwd=tmp_path)
    images = sorted(str(p) for p in out.glob("*.png"))
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "extrinsics", "--camera", str(out / "camera.yaml"),
                           "--mask", str(out / "mask.yaml"), *images, "--json", "-"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    truth = load_truth(out / "truth.json")
    T, T_true = np.array(got["world_from_camera"]), truth["world_from_camera"]
    rot = rotation_angle_deg(T[:3, :3], T_true[:3, :3])
    pos = np.linalg.norm(T[:3, 3] - T_true[:3, 3]) / np.linalg.norm(T_true[:3, 3])
    f = abs(got["focal_length_mm"] / truth["focal_length_mm"] - 1)
    print(f"\n{name}: rot {rot:.4f} deg, pos {pos:.2e} rel, f {f:.2e} rel, rms {got['rms_px']:.4f} px, "
          f"system {got['system']}, n {got['n_points']}")
    assert got["system"] == ("general" if name == "tsai-ncc" else "coplanar")
    assert got["n_points"] == (300 if name == "tsai-ncc" else 100)
    # measured: tsai-ncc 0.005 deg, 1e-4, 1.5e-4; tsai-cc (f = 270 mm at 6.6 m) 0.03 deg, 3.5e-3, 3.5e-3
    bounds = {"tsai-ncc": (0.05, 1e-3, 1e-3), "tsai-cc": (0.2, 1e-2, 1e-2)}[name]
    assert rot < bounds[0] and pos < bounds[1] and f < bounds[2]
    assert got["rms_px"] < 0.05


def test_bundled_sample_is_a_render_and_the_demo_recovers_it():
    folder = REPO / "samples" / "ncc"
    truth = load_truth(folder / "truth.json")
    assert truth["preset"] == "tsai-ncc"
    assert sum(f.stat().st_size for f in folder.iterdir()) < 2_000_000
    proc = subprocess.run([sys.executable, "-m", "calib.cli", "demo"], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("calib refined, from the images"))
    f, tx, ty, tz, rx, ry, rz = (float(v) for v in line.split()[5:12])
    assert f == pytest.approx(70.0, abs=0.05) and tz == pytest.approx(2000.0, abs=1.0)
    assert (rx, ry, rz) == pytest.approx((30.0, 1.0, 2.0), abs=0.02)


def test_render_cli_bad_options(tmp_path):
    for args, word in ((["--preset", "nope"], "unknown preset"), (["--preset", "tsai-cc", "--blur", "-1"], "--blur"),
                       (["--preset", "tsai-cc", "--vignetting", "1.5"], "--vignetting")):
        proc = subprocess.run([sys.executable, "-m", "calib.cli", "render", *args, "--out", str(tmp_path / "o")],
                              capture_output=True, text=True)
        assert proc.returncode in (2, 3) and word in proc.stderr and len(proc.stderr.splitlines()) == 1
        assert "Traceback" not in proc.stderr
        assert not any((tmp_path / "o").glob("*.png")) if (tmp_path / "o").exists() else True


def test_opencv_k1_k2_rendered_by_remap(tmp_path):
    """--k1/--k2 replace κ1 with OpenCV's radial model: camera.yaml carries dist_coeffs, the
    detected dots match the exact distorted projections, and the pose is recovered."""
    out = tmp_path / "k"
    subprocess.run([sys.executable, "-m", "calib.cli", "render", "--preset", "tsai-ncc", "--out", str(out),
                    "--k1", "-6.0", "--k2", "60.0"], check=True, capture_output=True)
    cam = calib.load_camera(out / "camera.yaml")
    assert cam.kappa1 == 0.0 and cam.dist_coeffs == (-6.0, 60.0, 0.0, 0.0, 0.0)
    truth = load_truth(out / "truth.json")
    mask = calib.load_mask(out / "mask.yaml")
    shift = 0.0
    for name, im in truth["images"].items():
        det = calib.detect_file(str(out / name), mask)
        assert np.linalg.norm(det.uv_px - im["uv_px"], axis=1).max() < 0.08
        ideal = cam.project(im["p_world"] @ PRESETS["tsai-ncc"].camera_from_world[:3, :3].T
                            + PRESETS["tsai-ncc"].camera_from_world[:3, 3], distort=False)
        shift = max(shift, np.linalg.norm(ideal - im["uv_px"], axis=1).max())
    assert shift > 3.0  # the distortion moves the corner dots by several pixels
    images = [str(out / n) for n in truth["images"]]
    batch = solve_views(detect_all(images, mask), mask, cam.replace(focal_mm=None), method="linear")
    res = batch.views[0].result
    assert rotation_angle_deg(res.world_from_camera[:3, :3], truth["world_from_camera"][:3, :3]) < 0.05
    assert res.focal_length_mm == pytest.approx(70.0, rel=1e-3)
