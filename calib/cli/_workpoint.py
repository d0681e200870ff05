"""``--work-point``, ``--work-point-frame``, ``--workspace`` and ``--plot``, shared by the commands
whose result locates points through a calibrated transform (``handeye``, ``extrinsics``,
``check``, ``rig``): the σ of the work point (:func:`calib.check.workpoint.work_point_sigma`) and a picture
of it over a workspace.

The frame of a work point is the frame the calibration maps the camera into: the flange for an
eye-in-hand camera (flange_from_camera), the world (robot base, or the mask's world frame for
extrinsics) for an eye-to-hand camera or an extrinsics result (world_from_camera). A point may
also be given in the camera frame (``--work-point-frame camera``: e.g. 0,0,400 is 400 mm down the
optical axis); any other frame is a usage error that says which frame the mount needs. For a rig
the frame is the rig's (its reference camera's), and the point is located through each other
camera (rig_from_camera).
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import InputError, UsageError

FRAMES = ("flange", "world", "rig", "camera")


def add_arguments(parser, natural: str, picture: bool = True, per_camera: bool = False) -> None:
    """Add the work-point options to ``parser``; ``natural`` says which frame the command's points are
    in; ``picture`` False leaves out ``--workspace`` and ``--plot``; ``per_camera`` (a rig, whose --plot
    is another's): ``--workspace`` and ``--work-point-plot DIR``, one picture per located camera."""
    parser.add_argument("--work-point", metavar="X,Y,Z",
                        help=f"a point (mm) whose σ as located through the calibration is reported, in {natural} "
                        "(see --work-point-frame; write --work-point=-10,0,250 when it starts with a minus)")
    parser.add_argument("--work-point-frame", choices=FRAMES, default=None,
                        help="the frame of --work-point: flange (eye-in-hand), world (eye-to-hand, extrinsics), "
                        "rig (rig) or camera (any); default: the mount's own")
    if not (picture or per_camera):
        return
    option = "--work-point-plot" if per_camera else "--plot"
    frames = "in the rig frame" if per_camera else "in the flange frame (eye-in-hand) or the world frame " \
        "(eye-to-hand, extrinsics)"
    parser.add_argument("--workspace", metavar="X0,Y0,Z0,X1,Y1,Z1",
                        help=f"a box (or a plane: one extent zero) for {option}, mm, {frames}; write "
                        "--workspace=-300,... for a minus")
    if per_camera:
        parser.add_argument("--work-point-plot", metavar="DIR",
                            help="with --workspace: write a map of the σ over it through each camera but the "
                            "reference, DIR/NAME.png")
    else:
        parser.add_argument("--plot", metavar="OUT.png", help="with --workspace: write a map of the σ over it as PNG")


def _picture_option(args) -> tuple:
    """(the value, the name) of the option that asks for the σ picture: --work-point-plot or --plot."""
    if hasattr(args, "work_point_plot"):
        return args.work_point_plot, "--work-point-plot"
    return args.plot, "--plot"


def parse_point(text: str, option: str = "--work-point") -> np.ndarray:
    """Three finite numbers X,Y,Z (mm), or a UsageError."""
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        v = np.array([])
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise UsageError(f"{option} must be three numbers X,Y,Z in mm, got {text!r}")
    return v


def check_arguments(args, frame: str, mount: str) -> None:
    """The options' consistency: ``frame`` is the frame of the command's transform ("flange" or
    "world"), ``mount`` says why (e.g. "an eye-in-hand camera"); before any work."""
    if args.work_point is not None:
        parse_point(args.work_point)
    given = args.work_point_frame
    if given is not None and args.work_point is None:
        raise UsageError("--work-point-frame needs --work-point X,Y,Z")
    if given is not None and given not in (frame, "camera"):
        raise UsageError(f"--work-point-frame {given}: with {mount} the calibration maps the camera into the "
                         f"{frame} frame: give the work point in the {frame} frame (or the camera frame)")
    if not hasattr(args, "workspace"):
        return
    plot, option = _picture_option(args)
    if (plot is None) != (args.workspace is None):
        raise UsageError(f"{option} and --workspace go together: the picture maps the σ over the workspace")
    if args.workspace is not None:
        from ..check.workpoint import parse_workspace

        try:
            parse_workspace(args.workspace)
        except InputError as exc:
            raise UsageError(f"--workspace: {exc}") from None


def work_point(args, T: np.ndarray, covariance: np.ndarray, frame: str, *, refits=(), n_stations=None):
    """The :class:`~calib.check.workpoint.WorkPointSigma` of ``--work-point`` through T (left frame
    ``frame``), or None without it; a camera-frame point is moved into ``frame`` first."""
    if args.work_point is None:
        return None
    from ..check.workpoint import work_point_sigma

    p = parse_point(args.work_point)
    if args.work_point_frame == "camera":
        p = T[:3, :3] @ p + T[:3, 3]
    return work_point_sigma(T, covariance, p, frame=frame, refits=refits, n_stations=n_stations)


def write_plot(args, outputs, T: np.ndarray, covariance: np.ndarray, frame: str, what: str) -> None:
    """Stage ``--plot``'s picture (``--workspace`` in ``frame``), when asked for."""
    if args.plot is None:
        return
    from ..check.picture import sigma_map_png
    from ..check.workpoint import parse_workspace

    png = sigma_map_png(T, covariance, parse_workspace(args.workspace), frame=frame,
                        heading=f"sigma of a point located through {what} ({frame} frame)")
    outputs.write_bytes(args.plot, png)


def hand_eye_transform(result) -> tuple:
    """(X, its 6 × 6 covariance, frame, X's name, refits) of a :class:`calib.handeye.HandEyeResult`:
    the covariance behind its reported σ (the first six parameters)."""
    name = "flange_from_camera" if result.eye_in_hand else "world_from_camera"
    cov = np.asarray(result.uncertainty["covariance"]["matrix"], dtype=float)[:6, :6]
    refits = [np.asarray(T, dtype=float) for T in ((result.validation or {}).get("refits") or {}).get(name, [])]
    return result.hand_eye, cov, "flange" if result.eye_in_hand else "world", name, refits


def mount_frame(eye_to_hand: bool) -> tuple:
    """(frame, mount) of :func:`check_arguments` for a hand-eye mount."""
    return ("world", "an eye-to-hand camera") if eye_to_hand else ("flange", "an eye-in-hand camera")


def extrinsics_transform(result) -> tuple:
    """(world_from_camera, its 6 × 6 left-increment covariance) of a
    :class:`calib.extrinsics.ExtrinsicsResult`, or None without an uncertainty (``--method linear``)."""
    from ..check.workpoint import world_from_camera_covariance

    unc = result.uncertainty or {}
    if "covariance" not in unc:
        return None
    cov = np.asarray(unc["covariance"]["matrix"], dtype=float)[:6, :6]
    return result.world_from_camera, world_from_camera_covariance(result.camera_from_world, cov)


def extrinsics_report(args, result, outputs, data: dict, name: str = "") -> None:
    """``--work-point`` and ``--plot`` of one extrinsics result: the summary lines, ``work_point``
    in ``data`` (its JSON mapping), the picture staged."""
    if args.work_point is None and args.plot is None:
        return
    got = extrinsics_transform(result)
    if got is None:
        raise UsageError("--work-point and --plot need the uncertainty of --method refined")
    T, cov = got
    wp = work_point(args, T, cov, "world")
    if wp is not None:
        if not outputs.to_stdout:
            print(("== " + name + ": " if name else "") + wp.summary())
        data["work_point"] = wp.to_dict()
    write_plot(args, outputs, T, cov, "world", "world_from_camera")


def _rig_transforms(result) -> dict:
    """camera name -> (rig_from_camera, its 6 × 6 left-increment covariance), each camera but the reference."""
    from ..check.workpoint import world_from_camera_covariance

    out = {}
    for name, block in result.pose_covariances(result.covariance).items():
        c = result.names.index(name)
        out[name] = result.rig_from_camera(c), world_from_camera_covariance(result.camera_from_rig(c), block)
    return out


def rig_report(args, result, data: dict, quiet: bool) -> None:
    """``--work-point`` of a :class:`calib.rig.RigResult`: the point (rig frame) located through each
    camera but the reference (rig_from_camera, with the covariance of its camera_from_rig pose), the
    summary lines unless ``quiet``, and ``work_point`` {camera name: mapping} in ``data``."""
    if args.work_point is None:
        return
    out = {}
    for name, (T, cov) in _rig_transforms(result).items():
        wp = work_point(args, T, cov, "rig")
        if not quiet:
            print(f"== through camera {name}: " + wp.summary())
        out[name] = wp.to_dict()
    data["work_point"] = out


def rig_picture_names(cameras: list, reference: str | None) -> list:
    """The files of ``--work-point-plot``: NAME.png for each camera but the reference (default the first)."""
    ref = cameras[0] if reference is None else reference
    return [f"{name}.png" for name in cameras if name != ref]


def write_rig_plots(args, outputs, result) -> None:
    """Stage ``--work-point-plot``'s pictures: the σ over ``--workspace`` (rig frame) through each
    camera but the reference, when asked for."""
    if args.work_point_plot is None:
        return
    from ..check.picture import sigma_map_png
    from ..check.workpoint import parse_workspace

    box = parse_workspace(args.workspace)
    for name, (T, cov) in _rig_transforms(result).items():
        png = sigma_map_png(T, cov, box, frame="rig", heading=f"sigma of a point located through camera {name} "
                            "(rig_from_camera, rig frame)")
        outputs.write_bytes(os.path.join(args.work_point_plot, f"{name}.png"), png)
