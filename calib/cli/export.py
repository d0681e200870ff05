"""Write a calibrated camera frame in a robot controller's own text (KUKA, ABB, UR, FANUC, ...).

Reads the JSON of calib handeye, calib extrinsics or calib rig. The frame kind follows the
result: an eye-in-hand flange_from_camera is a tool (its TCP at the camera's optical centre, z
along the optical axis); an eye-to-hand world_from_camera, or an extrinsics result's
world_from_camera, is a base (user) frame; a rig's cameras are base frames in the rig frame
(--frame tool: the rig frame is the flange). The transform is written as it is, never
inverted: the tool is the camera in the flange.

Formats (docs/file-formats.md, "Controller frames"): kuka TOOL_DATA/BASE_DATA (mm, deg, R = Rz(A)
Ry(B) Rx(C)); abb tooldata/wobjdata (mm, q1 = w); ur p[...] (m, rotation vector rad); fanuc
UTOOL/UFRAME X Y Z W P R (mm, deg, R = Rz(R) Ry(P) Rx(W)); yaskawa tool X Y Z Rx Ry Rz, user
frame by ORG, XX, XY; staubli VAL3 trsf (mm, deg, R = Rx Ry Rz); urdf fixed joint (m, rad,
rpy); ros2 static_transform_publisher arguments (m, quaternion); easy_handeye YAML.

The text goes to standard output, or to --out FILE. Robot poses files can give the same KUKA,
ABB, UR and FANUC forms back in a `pose` column (calib handeye --robot).
"""

from __future__ import annotations

import sys

from ..errors import InputError, UsageError
from ..export import FORMATS, FRAME_KINDS, export_text
from ..io import write_atomic
from ._output import STDOUT, Outputs
from ._parsing import add_command

EPILOG = """examples:
  calib handeye --camera cam.yaml --mask mask.yaml --robot poses.csv images/*.png --json handeye.json
  calib export handeye.json --to kuka --index 3        # TOOL_DATA[3]={X ...,Y ...,Z ...,A ...,B ...,C ...}
  calib export handeye.json --to abb --name tCam --out cam_tool.mod
  calib export handeye.json --to ros2 --parent tool0 --name camera_optical_frame
  calib export rig.json --to urdf --camera left
"""


def add_parser(sub) -> None:
    """Add ``calib export`` to the subcommands ``sub``."""
    ex = add_command(sub, "export", sys.modules[__name__], epilog=EPILOG)
    ex.add_argument("result", metavar="RESULT.json", help="JSON of calib handeye, calib extrinsics or calib rig")
    ex.add_argument("--to", required=True, choices=tuple(FORMATS), metavar="FORMAT",
                    help="controller format: " + "; ".join(f"{k}: {v.summary}" for k, v in FORMATS.items()))
    ex.add_argument("--frame", choices=FRAME_KINDS, default=None,
                    help="tool or base frame (default: the result's own: eye-in-hand is a tool; eye-to-hand and "
                    "extrinsics a base frame; a rig's cameras base frames, or tools with --frame tool)")
    ex.add_argument("--name", default=None, metavar="NAME",
                    help="the frame's name on the controller (default per format, e.g. CAMERA, tCamera; a rig "
                    "camera's own name)")
    ex.add_argument("--index", type=int, default=None, metavar="N",
                    help="its number: KUKA TOOL_DATA[N]/BASE_DATA[N], FANUC UTOOL/UFRAME N, Yaskawa tool/user "
                    "frame N (default 1)")
    ex.add_argument("--parent", default=None, metavar="FRAME",
                    help="ROS parent frame (urdf, ros2, easy_handeye; default tool0 for a tool, base_link for an "
                    "eye-to-hand camera, world for extrinsics, rig for a rig)")
    ex.add_argument("--camera", default=None, metavar="NAME", help="one camera of a rig result (default: all)")
    ex.add_argument("--out", default=None, metavar="FILE", help="write the text to FILE ('-' or none: stdout)")


def run(args) -> bool:
    """Run ``calib export``; True on success."""
    out = None if args.out in (None, STDOUT) else args.out
    outputs = Outputs.plan(args, [("result", args.result)], files=("out",) if out else ())
    try:
        text = export_text(args.result, args.to, frame=args.frame, name=args.name, index=args.index,
                           parent=args.parent, camera=args.camera)
    except InputError as exc:
        if exc.source is None:  # an option's value (--name, --index)
            raise UsageError(exc.detail) from None
        raise
    if out is None:
        sys.stdout.write(text)
        return True
    with outputs:
        outputs.write(out, write_atomic, text)
    return True
