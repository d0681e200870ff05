"""The subpackages and the former single modules give every public name they gave before the
camera, io and extrinsics modules were split (the lists are those of calib 0.2.0.dev0 before
the split), and each name is the package's own object."""

from __future__ import annotations

import importlib

import pytest

BEFORE = {
    "calib.camera": ["Camera", "camera_from_dict", "load_camera"],
    "calib.io": ["DISTORTION_FIT_GRID", "MATRIX_LAST_ROW_TOL", "MATRIX_ORTHONORMAL_TOL", "ROBOT_EULER_COLUMNS",
                 "ROBOT_QUATERNION_COLUMNS", "ROBOT_ROTATIONS", "ROBOT_UNITS", "UNITS_RATIO_RANGE", "load_points",
                 "load_robot_poses", "opencv_distortion", "robot_units_warning", "safe_load_yaml", "save_points",
                 "write_atomic", "write_in_place", "write_json", "write_opencv_yaml"],
    "calib.extrinsics": ["ESTIMABLE", "IncrementalExtrinsics", "LineCorrespondences", "LinearSystem", "METHODS",
                         "ProjectionModel", "RecursiveLeastSquares", "Refinement", "Result", "RotationSolution",
                         "check_cheirality", "classify_points", "lines_from_explicit", "lines_from_points",
                         "lone_point_off_plane", "plane_frame", "ransac_extrinsics", "refine",
                         "reprojection_residuals", "rotation_from_lines", "solve_extrinsics",
                         "solve_extrinsics_from_lines", "translation_from_lines", "translation_from_points",
                         "uncertainty"],
    # the views as detected; solving them is calib.extrinsics.solve_views, drawing them calib.pictures
    "calib.targets": ["DetectedView", "Detection", "Failure", "ImageError", "Mask", "MaskNotFoundError", "TYPES",
                      "detect", "detect_all", "detect_file", "load_mask", "mask_from_dict", "read_image",
                      "views_from_detections"],
    "calib.pictures": ["GAIN", "Reprojection", "draw_overlay", "write_overlays"],
    # the front door: its own two names (the names of .pose and .geometry are imported from there)
    "calib.extrinsics.solve": ["solve_extrinsics", "solve_extrinsics_from_lines"],
}


@pytest.mark.parametrize("module", sorted(BEFORE))
def test_every_name_is_still_given(module):
    mod = importlib.import_module(module)
    missing = [n for n in BEFORE[module] if not hasattr(mod, n)]
    assert missing == [], f"{module} no longer gives {missing}"
    if module.count(".") == 1:  # a package: its __all__ lists them
        assert set(BEFORE[module]) <= set(mod.__all__)


@pytest.mark.parametrize("module", ["calib.extrinsics.solve"])
def test_a_former_module_gives_the_same_objects_as_the_new_ones(module):
    mod = importlib.import_module(module)
    for name in BEFORE[module]:
        obj = getattr(mod, name)
        home = importlib.import_module(obj.__module__) if hasattr(obj, "__module__") and callable(obj) else None
        if home is not None:
            assert getattr(home, name) is obj  # defined once, where it lives
        pkg = importlib.import_module(module.rsplit(".", 1)[0])
        if hasattr(pkg, name):
            assert getattr(pkg, name) is obj


def test_calib_still_gives_its_names():
    import calib

    for name in calib.__all__:
        assert hasattr(calib, name), name
    assert calib.Camera is importlib.import_module("calib.camera").Camera
    assert calib.load_camera is importlib.import_module("calib.camera.files").load_camera
