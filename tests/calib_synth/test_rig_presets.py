"""The synthetic rigs: their geometry (partial overlap, connected cameras) and the dataset writer."""

import json

import numpy as np

from calib.camera import load_camera
from calib.targets import detect_file, load_mask
from calib_synth.rig import OpenCVLens, RigPreset, render_rig, rig_preset, rig_views


def test_stereo_preset_both_cameras_see_every_placement():
    p = rig_preset("stereo")
    seen = p.visible()
    assert seen["left"] == seen["right"] == list(range(13))


def test_rig4_overlaps_partially_and_connects():
    p = rig_preset("rig4")
    seen = p.visible()
    count = np.zeros(len(p.placements), int)
    for placements in seen.values():
        count[placements] += 1
    assert len(p.placements) == 30 and count.min() >= 2 and count.max() < 4  # none seen by all four
    names = list(p.cameras)
    for a, b in zip(names, names[1:]):  # neighbours share placements
        assert len(set(seen[a]) & set(seen[b])) >= 5


def test_views_are_the_projections_of_the_truth():
    p = rig_preset("rig4")
    views = rig_views(p)
    n = "cam3"
    k = next(iter(views[n]))
    T = p.camera_from_rig[n] @ p.placements[int(k) - 1]
    cam = p.cameras[n]
    p_cam = p.mask.points_mask() @ T[:3, :3].T + T[:3, 3]
    assert np.allclose(views[n][k][1], cam.project(p_cam), atol=1e-9)


def test_opencv_lens_undistorts_as_the_camera_does():
    cam = rig_preset("stereo").cameras["left"]
    uv = np.random.default_rng(0).uniform([0, 0], [640, 480], (200, 2))
    assert np.abs(OpenCVLens(cam).undistort_pixels(uv) - cam.undistort_pixels(uv)).max() < 1e-6


def test_render_rig_writes_images_cameras_and_truth(tmp_path):
    p = rig_preset("stereo")
    small = RigPreset("stereo", p.cameras, p.camera_from_rig, p.mask, p.image_size, p.placements[:1])
    written = render_rig(small, str(tmp_path))
    names = sorted(path.split("/")[-1] for path in written)
    assert names == ["left-01.png", "left.yaml", "mask.yaml", "right-01.png", "right.yaml", "truth.json"]
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert np.allclose(truth["cameras"]["right"]["rig_from_camera"], np.linalg.inv(p.camera_from_rig["right"]))
    assert np.allclose(load_camera(tmp_path / "right.yaml").camera_matrix(), p.cameras["right"].camera_matrix())
    mask = load_mask(tmp_path / "mask.yaml")
    for side in ("left", "right"):
        det = detect_file(str(tmp_path / f"{side}-01.png"), mask)
        exact = np.array(truth["views"][side]["01"])
        assert np.sqrt(np.mean(np.sum((det.uv_px - exact) ** 2, axis=1))) < 0.2
