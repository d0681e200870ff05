"""The ``calib`` command line: a thin layer over the library.

Exit codes:

==  =====================================================================
0   success
1   a batch in which some inputs failed (the others are still written)
2   usage error (bad or missing options)
3   bad input: a missing, empty or malformed file, or invalid values
4   the data cannot determine the pose (degenerate geometry)
==  =====================================================================

Every error is one line on stderr, ``calib: error: <input>: <problem>``; no
traceback is shown and no partial output file is left behind.
"""

from __future__ import annotations

import argparse
import os
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from . import __version__
from .camera import load_camera
from .errors import CalibrationError, DegenerateConfigurationError, InputError
from .extrinsics import METHODS, solve_extrinsics
from .io import load_points, write_json
from .transforms import euler_zyx_from_matrix

EXIT_OK, EXIT_PARTIAL, EXIT_USAGE, EXIT_INPUT, EXIT_DEGENERATE = 0, 1, 2, 3, 4

EXTRINSICS_EXAMPLE = """example:
  calib extrinsics --camera camera.yaml --points NCC_CD.DAT
  calib extrinsics --camera camera.yaml --points pts.csv --fix-focal --json pose.json
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        self.exit(EXIT_USAGE, f"calib: error: {message} (see calib {self.prog.split()[-1]} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="calib", description="Camera extrinsics from 2-D/3-D line correspondences "
                     "(Tsai's camera model; paper 2) and robot hand-eye calibration.",
                     epilog="run 'calib COMMAND --help' for the options of one command; 'calib demo' to try it")
    parser.add_argument("--version", action="version", version=f"calib {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    ext = sub.add_parser("extrinsics", help="pose, focal length and S_x of one view from a points file",
                         description="Estimate world_from_camera, the focal length f and the scale factor "
                         "S_x of one view: paper 2's line system (eq 9), then the translation by point "
                         "least squares (eqs 11-16). Planar targets use the coplanar reduced system.",
                         epilog=EXTRINSICS_EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    ext.add_argument("--camera", required=True, metavar="CAMERA.yaml",
                     help="camera file: model tsai, model opencv, or an OpenCV FileStorage calibration")
    ext.add_argument("--points", required=True, metavar="FILE",
                     help="points file: 'xw yw zw Xf Yf' lines (Tsai) or CSV with header x,y,z,u,v")
    ext.add_argument("--method", choices=METHODS, default="linear", help="linear: the paper's method (default)")
    ext.add_argument("--fix-focal", action="store_true", help="keep f from the camera file (focal_mm)")
    ext.add_argument("--fix-sx", action="store_true", help="keep S_x from the camera file")
    ext.add_argument("--pivot", default="auto", choices=("auto", "r22"),
                     help="normalisation of eq 9: r22 as in the paper, or auto (r22 unless it is near 0)")
    ext.add_argument("--json", metavar="OUT", help="write the result as JSON to OUT ('-' for stdout)")

    sub.add_parser("demo", help="run the main job on the bundled sample (Willson's NCC_CD.DAT)",
                   description="Solve Willson's synthetic non-coplanar Tsai data with the paper's linear "
                   "method and print the result beside Willson's generating values.")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return {"extrinsics": _cmd_extrinsics, "demo": _cmd_demo}[args.command](args)
    except InputError as exc:
        return _fail(str(exc), EXIT_INPUT)
    except DegenerateConfigurationError as exc:
        return _fail(str(exc), EXIT_DEGENERATE)
    except CalibrationError as exc:
        return _fail(str(exc), EXIT_DEGENERATE)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except BrokenPipeError:  # e.g. `calib demo | head -1`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


def _fail(message: str, code: int) -> int:
    print(f"calib: error: {' '.join(message.split())}", file=sys.stderr)
    return code


def _check_output(path: str | None) -> None:
    """Fail before any work when an output file cannot be written."""
    if path and path != "-":
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise InputError(f"folder {folder} does not exist", f"output {path}")
        if not os.access(folder, os.W_OK):
            raise InputError(f"folder {folder} is not writable", f"output {path}")


def _write_json(path: str, data) -> None:
    try:
        write_json(path, data)
    except OSError as exc:
        raise InputError(f"cannot write: {exc.strerror}", f"output {path}") from None
    print(f"wrote {path}")


def _cmd_extrinsics(args) -> int:
    _check_output(args.json)
    camera = load_camera(args.camera)
    if args.fix_focal and camera.focal_mm is None:
        raise InputError("--fix-focal needs focal_mm in the camera file", f"camera file {args.camera}")
    p_world, uv_px = load_points(args.points)
    try:
        result = solve_extrinsics(p_world, uv_px, camera, method=args.method, fix_focal=args.fix_focal,
                                  fix_sx=args.fix_sx, pivot=args.pivot)
    except InputError as exc:
        raise exc.with_source(f"points file {args.points}") from None
    except DegenerateConfigurationError as exc:
        raise DegenerateConfigurationError(f"points file {args.points}: degenerate configuration: {exc}", rank=exc.rank,
                                           condition_number=exc.condition_number) from None
    if args.json == "-":
        print(result.to_json())
        return EXIT_OK
    print(result.summary())
    if args.json:
        _write_json(args.json, result.to_dict())
    return EXIT_OK


def _willson_pose(result) -> tuple[np.ndarray, np.ndarray]:
    """T (mm) and (Rx, Ry, Rz) in degrees in Willson's convention P_cam = R P_world + T, R = Rz Ry Rx."""
    cam_from_world = result.camera_from_world
    a, b, g = np.degrees(euler_zyx_from_matrix(cam_from_world[:3, :3]))
    return cam_from_world[:3, 3], np.array([g, b, a])


def sample_path(name: str) -> Path:
    """A bundled sample file: installed as the package ``calib.samples``, or the
    repository's ``samples/`` folder when calib is imported from a source tree."""
    try:
        folder = Path(str(resources.files("calib.samples")))
    except ModuleNotFoundError:
        folder = Path(__file__).resolve().parent.parent / "samples"
    return folder / name


def _cmd_demo(args) -> int:
    camera = load_camera(sample_path("camera_star1.yaml"))
    p_world, uv_px = load_points(sample_path("NCC_CD.DAT"))
    ref = yaml.safe_load(sample_path("willson_ncc.yaml").read_text())
    gen, basic = ref["generating"], ref["basic"]
    plain = solve_extrinsics(p_world, uv_px, camera)
    with_k1 = solve_extrinsics(p_world, uv_px, camera.replace(kappa1=gen["kappa1"]))

    print("calib demo: Willson's synthetic Tsai data NCC_CD.DAT (300 points on 3 planes), Photometrics Star I")
    print("paper 2's linear method: line system (eq 9) -> R, f, S_x; point least squares (eq 14) -> T")
    print("convention of the table: P_cam = R P_world + T, R = Rz Ry Rx (Willson's)\n")
    header = f"{'':34s}{'f mm':>9s}{'Tx mm':>10s}{'Ty mm':>10s}{'Tz mm':>10s}{'Rx deg':>9s}{'Ry deg':>9s}" \
             f"{'Rz deg':>9s}{'sx':>10s}{'rms px':>8s}"
    print(header)
    print("-" * len(header))

    def row(name, f, T, Rdeg, sx, rms=None):
        rms_s = f"{rms:8.3f}" if rms is not None else f"{'':8s}"
        print(f"{name:34s}{f:9.3f}{T[0]:10.3f}{T[1]:10.3f}{T[2]:10.3f}{Rdeg[0]:9.4f}{Rdeg[1]:9.4f}{Rdeg[2]:9.4f}"
              f"{sx:10.6f}{rms_s}")

    for name, res in (("calib linear (distortion ignored)", plain), ("calib linear (kappa1 known)", with_k1)):
        T, Rdeg = _willson_pose(res)
        row(name, res.focal_length_mm, T, Rdeg, res.sx, res.rms_px)
    row("Willson generating values", gen["f_mm"], gen["T_mm"], gen["R_deg"], gen["sx"])
    row("Willson basic Tsai (Cx,Cy=258,204)", basic["f_mm"], basic["T_mm"], basic["R_deg"], basic["sx"])
    print("\nworld_from_camera (distortion ignored), the camera pose in the world frame:")
    print(plain.summary())
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
