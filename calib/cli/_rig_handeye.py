"""``calib handeye --rig RIG.json --images NAME=GLOB ...``: a rig of cameras on a robot.

The rig (every camera's intrinsics and rig_from_camera) comes from ``calib rig --json``; each
camera's images are a quoted glob with a ``*``, matched across the cameras by the part the ``*``
matched, as ``calib rig`` does: ``left*.png`` and ``right*.png`` make ``left03.png`` and
``right03.png`` one station, ``03``. A station's robot pose is the row of POSES.csv that names one
of its images (by path, file name or stem, as for one camera) or its key (a row ``03``).
"""

from __future__ import annotations

import sys

from ..errors import InputError, UsageError
from ..handeye.rig import calibrate_rig_hand_eye
from ..handeye.rig_model import load_rig_cameras
from ..io import load_robot_poses, pose_for_image, write_json
from ..rig.matching import match_images
from ..targets import load_mask
from ._batch import detect_images, report_failures, split_detections
from ._output import Outputs
from ._parsing import check_jobs

#: Options of ``calib handeye`` that a rig does not take, and why.
NOT_WITH_RIG = {"camera": "the rig file gives the cameras: give --camera or --rig, not both",
                "points": "with --rig the stations come from images (--images NAME=GLOB)",
                "overlay": "--overlay is for one camera", "points_out": "--points-out is for one camera",
                "estimate": "the rig's intrinsics are held (calibrate them with calib rig --estimate-intrinsics)",
                "fix_focal": "the rig's intrinsics are held", "yaml": "--yaml (easy_handeye) is for one camera",
                "work_point": "--work-point is for one camera", "workspace": "--workspace is for one camera"}


def check_rig_arguments(args) -> dict:
    """The globs by camera name of --images NAME=GLOB, the rest of the command line checked."""
    for dest, why in NOT_WITH_RIG.items():
        if getattr(args, dest, None):
            raise UsageError(f"--{dest.replace('_', '-')} cannot be given with --rig: {why}")
    if args.images:
        raise UsageError(f"with --rig give each camera's images as --images NAME='GLOB', not as arguments "
                         f"(got {args.images[0]!r})")
    if not args.mask:
        raise UsageError("--rig needs --mask MASK.yaml (the mask to detect in the images)")
    if not args.rig_images:
        raise UsageError("--rig needs --images NAME='GLOB' for at least one of the rig's cameras")
    check_jobs(args.jobs)
    globs = {}
    for text in args.rig_images:
        name, sep, pattern = text.partition("=")
        if not sep or not name.strip() or not pattern:
            raise UsageError(f"--images {text!r}: expected NAME=GLOB")
        if name.strip() in globs:
            raise UsageError(f"--images: the camera name {name.strip()!r} is given twice")
        globs[name.strip()] = pattern
    return globs


def station_poses(stations: dict, poses: dict, source: str) -> dict:
    """Station key -> world_from_flange: the row naming one of its images, else its key; an error
    for a station without a row, one matching two rows, or a row matched by two stations."""
    out, used = {}, {}
    for key, images in stations.items():
        rows = {}
        for path in [*images.values(), key]:
            try:
                row, pose = pose_for_image(path, poses, source)
            except InputError:
                continue
            rows[row] = pose
        if not rows:
            raise InputError(f"no row for station {key!r} (its images {', '.join(images.values())}); a row names "
                             "one of its images or the station", source)
        if len(rows) > 1:
            a, b = list(rows)[:2]
            raise InputError(f"station {key!r} (its images {', '.join(images.values())}) matches the rows {a!r} "
                             f"and {b!r}: one station has one row", source)
        row = next(iter(rows))
        if row in used:
            raise InputError(f"stations {used[row]!r} and {key!r} both match the row {row!r}: one row is one station",
                             source)
        used[row] = key
        out[key] = rows[row]
    return out


def run_rig(args, robot: dict) -> bool:
    """Run ``calib handeye --rig``; True when every image gave a view."""
    globs = check_rig_arguments(args)
    rig = load_rig_cameras(args.rig)
    for name in globs:
        if name not in rig.names:
            raise UsageError(f"--images {name}=...: {name!r} is not a camera of the rig {args.rig} (its cameras: "
                             f"{', '.join(rig.names)})")
    images = {name: match_images(pattern) for name, pattern in globs.items()}
    stations = {}
    for name in rig.names:
        for key, path in images.get(name, {}).items():
            stations.setdefault(key, {})[name] = path
    stations = dict(sorted(stations.items()))
    every = [p for views in stations.values() for p in views.values()]
    outputs = Outputs.plan(args, [("rig file", args.rig), ("mask file", args.mask), ("robot poses", args.robot),
                                  *(("image", p) for p in every)], files=("json",))
    mask = load_mask(args.mask)
    poses = station_poses(stations, load_robot_poses(args.robot, args.robot_units, args.robot_rotation),
                          f"robot poses {args.robot}")
    found, failures = split_detections(detect_images(every, mask, args.jobs))
    report_failures(failures, fatal=not found)
    detections = dict(found)
    keys, views = [], []
    for key, cams in stations.items():
        view = {n: (detections[p].p_mask, detections[p].uv_px) for n, p in cams.items() if p in detections}
        if view:  # a station whose every image failed is among the failures
            keys.append(key)
            views.append(view)
    known = {}
    if args.eye_to_hand and mask.flange_from_mask is not None:
        known["flange_from_mask"] = mask.flange_from_mask
    if not args.eye_to_hand and mask.world_from_mask_known:
        known["world_from_mask"] = mask.world_from_mask
    result = calibrate_rig_hand_eye([poses[k] for k in keys], views, rig, eye_to_hand=args.eye_to_hand,
                                    pixel_sigma=args.pixel_sigma, names=keys, **robot, **known)
    if not outputs.to_stdout:
        print(result.summary())
    data = result.to_dict()
    data.update(rig=args.rig, robot_poses=args.robot,
                images={k: stations[k] for k in keys}, errors=[{"image": f.image, "error": f.message}
                                                               for f in failures])
    with outputs:
        if args.json:
            outputs.write(args.json, write_json, data)
    for w in result.warnings:
        print(f"calib: warning: {' '.join(w.split())}", file=sys.stderr)
    return not failures
