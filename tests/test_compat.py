"""What users imported from calib 0.1 still imports: the top-level names, and the old module
paths (with a DeprecationWarning that names the new one)."""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import pytest

import calib
from calib import _compat

#: calib 0.1's ``calib.__all__``
NAMES_01 = [
    "Camera", "load_camera", "camera_from_dict",
    "CalibrationError", "DegenerateConfigurationError", "InputError",
    "solve_extrinsics", "solve_extrinsics_from_lines", "calibrate_hand_eye", "HandEyeResult",
    "LineCorrespondences", "lines_from_points", "lines_from_explicit",
    "Result", "IncrementalExtrinsics", "RecursiveLeastSquares",
    "Mask", "load_mask", "Detection", "detect", "detect_file", "read_image", "ImageError", "MaskNotFoundError",
]

#: a name each old module had, and where it is now
OLD_NAMES = {
    "calib.lines": "lines_from_points", "calib.solvers": "rotation_from_lines",
    "calib.translation": "translation_from_points", "calib.rls": "IncrementalExtrinsics",
    "calib.refine": "refine", "calib.robust": "ransac_extrinsics", "calib.result": "ExtrinsicsResult",
    "calib.masks": "load_mask", "calib.detection": "detect_file", "calib.views": "detect_all",
    "calib.overlay": "write_overlays", "calib.outputs": "Outputs", "calib.cli_slit": "add_parser",
}


@pytest.mark.parametrize("name", NAMES_01)
def test_every_top_level_name_of_0_1_is_still_there(name):
    assert name in calib.__all__ and getattr(calib, name) is not None


def test_the_old_module_table_is_complete():
    assert set(OLD_NAMES) == set(_compat.MOVED)


@pytest.mark.parametrize("old", sorted(OLD_NAMES))
def test_an_old_module_path_imports_with_a_deprecation_warning(old):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*import {_compat.MOVED[old]}"):
        module = importlib.import_module(old)
    new = importlib.import_module(_compat.MOVED[old])
    name = OLD_NAMES[old]
    assert getattr(module, name) is getattr(new, name)  # the same object, not a copy


def test_old_from_import_syntax_works_in_a_fresh_process():
    code = ("import warnings; warnings.simplefilter('error', DeprecationWarning)\n"
            "try:\n    from calib.refine import ESTIMABLE\nexcept DeprecationWarning as w:\n    print('warned:', w)\n"
            "warnings.simplefilter('ignore')\nfrom calib.refine import ESTIMABLE\nprint(ESTIMABLE)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "warned: calib.refine is deprecated" in out and "'sx'" in out


def test_the_subpackages_that_were_modules_keep_their_names():
    # calib.camera, calib.extrinsics, calib.handeye, calib.slit, calib.io were modules in 0.1
    from calib.camera import Camera, camera_from_dict, load_camera  # noqa: F401
    from calib.extrinsics import METHODS, classify_points, solve_extrinsics  # noqa: F401
    from calib.handeye import HandEyeResult, calibrate_hand_eye  # noqa: F401
    from calib.io import load_points, load_robot_poses, save_points, write_atomic  # noqa: F401
    from calib.slit import SlitSetup, correct_path, estimate_pose_3d  # noqa: F401
    assert METHODS == ("linear", "refined")


def test_the_deprecated_exit_codes_agree_with_the_command_line():
    from calib import errors
    from calib.cli import main as _main  # noqa: F401  (the function; the module is in sys.modules)

    cli_main = sys.modules["calib.cli.main"]
    for name, value in errors.DEPRECATED_EXIT_CODES.items():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert getattr(errors, name) == value == getattr(cli_main, name)
        assert "use calib.cli.main." + name in str(caught[0].message)
