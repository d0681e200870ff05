"""Centroid bias of the projected dots of the tsai presets.

For every dot of the tsai-ncc and tsai-cc presets, the area centroid of the projected circle
minus the projection of its centre, with and without lens distortion.

The dots are circles of radius 0.25 x spacing, as calib_synth/render.py draws them; 720 boundary
points of each are projected with camera.project, with the preset's lens distortion and
without it (perspective alone).
"""

from __future__ import annotations

from calib_synth.studies._common import add_json, add_study, emit_json, print_table

NAME = "ellipse-bias"

#: Boundary samples of a dot for its projected area centroid.
DOT_SAMPLES = 720


def dot_centroid_bias(camera, camera_from_mask, centres_mask, radius_mm: float, n_samples: int = DOT_SAMPLES):
    """Bias of the projected dots' area centroids from the projections of their centres.

    Each dot is a circle of ``radius_mm`` about a centre in the mask plane (z = 0 of the
    mask frame); ``n_samples`` points of its boundary are projected with
    ``camera.project`` (lens distortion included when the camera has it) and the area
    centroid of that polygon is compared with the projected centre.

    Parameters
    ----------
    camera : Camera
        With ``focal_mm``.
    camera_from_mask : ndarray (4, 4)
    centres_mask : ndarray (N, 3), mm
    radius_mm : float

    Returns
    -------
    bias : ndarray (N, 2), px
        Centroid minus projected centre.
    centre_uv : ndarray (N, 2), px
        Projected centres.
    area : ndarray (N,), px²
        Area of each projected dot.
    """
    import numpy as np

    from calib.transforms import apply_transform

    centres = np.asarray(centres_mask, float).reshape(-1, 3)
    theta = 2.0 * np.pi * np.arange(n_samples) / n_samples
    ring = radius_mm * np.column_stack([np.cos(theta), np.sin(theta), np.zeros(n_samples)])
    boundary = (centres[:, None, :] + ring[None]).reshape(-1, 3)
    uv = camera.project(apply_transform(camera_from_mask, boundary)).reshape(len(centres), n_samples, 2)
    centre_uv = camera.project(apply_transform(camera_from_mask, centres))
    x, y = (uv - centre_uv[:, None, :]).transpose(2, 0, 1)  # about the projected centre, against cancellation
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = cross.sum(axis=1) / 2.0
    bias = np.column_stack([((x + xn) * cross).sum(axis=1), ((y + yn) * cross).sum(axis=1)]) / (6.0 * area[:, None])
    return bias, centre_uv, np.abs(area)


def ellipse_bias(presets=("tsai-ncc", "tsai-cc")) -> dict:
    """Centroid bias of every dot of each preset, with and without its lens distortion.

    Dots are circles of radius 0.25 × spacing (as calib_synth/render.py draws them) about the
    mask points, at every shot offset (as :func:`calib_synth.presets.exact_points`).

    Returns
    -------
    dict
        ``{"study": "ellipse-bias", "samples", "rows": [{"preset", "distortion", "kappa1",
        "n_dots", "dot_diameter_px", "bias_mean_px", "bias_median_px", "bias_max_px",
        "bias_mean_vec_px"}, ...]}``; bias magnitudes are |centroid − projected centre|, px,
        and ``dot_diameter_px`` is the mean diameter of a circle of the dots' area.
    """
    import numpy as np

    from calib.transforms import make_transform
    from calib_synth.presets import preset

    rows = []
    for name in presets:
        p = preset(name)
        radius = 0.25 * p.mask.spacing_mm
        centres = p.mask.points_mask()
        world_from_mask = p.mask.world_from_mask
        for distortion in (True, False):
            camera = p.camera if distortion else p.camera.replace(kappa1=0.0)
            bias, area = [], []
            for offset in p.offsets():
                camera_from_mask = p.camera_from_world @ make_transform(world_from_mask[:3, :3],
                                                                        world_from_mask[:3, 3] + offset)
                b, _, a = dot_centroid_bias(camera, camera_from_mask, centres, radius)
                bias.append(b)
                area.append(a)
            bias, area = np.vstack(bias), np.concatenate(area)
            size = np.linalg.norm(bias, axis=1)
            rows.append({"preset": name, "distortion": distortion, "kappa1": camera.kappa1, "n_dots": len(bias),
                         "dot_diameter_px": float(np.mean(2.0 * np.sqrt(area / np.pi))),
                         "bias_mean_px": float(size.mean()), "bias_median_px": float(np.median(size)),
                         "bias_max_px": float(size.max()), "bias_mean_vec_px": bias.mean(axis=0).tolist()})
    return {"study": "ellipse-bias", "samples": DOT_SAMPLES, "rows": rows}


def ellipse_bias_table(data: dict) -> str:
    lines = [f"ellipse-bias: area centroid of each projected dot (radius 0.25 x spacing, {data['samples']} boundary "
             "points, camera.project) minus the projection of its centre, px",
             f"{'preset':8s}  {'distortion':10s}  {'dots':>4s}  {'diam px':>7s}  {'mean':>8s}  {'median':>8s}  "
             f"{'max':>8s}  {'mean vector (u, v)':>22s}"]
    for r in data["rows"]:
        du, dv = r["bias_mean_vec_px"]
        dist = f"k1={r['kappa1']:g}" if r["distortion"] else "none"
        lines.append(f"{r['preset']:8s}  {dist:10s}  {r['n_dots']:4d}  {r['dot_diameter_px']:7.2f}  "
                     f"{r['bias_mean_px']:8.5f}  {r['bias_median_px']:8.5f}  {r['bias_max_px']:8.5f}  "
                     f"({du:+9.5f}, {dv:+9.5f})")
    return "\n".join(lines)


def add_parser(sub) -> None:
    eb = add_study(sub, NAME, __doc__)
    add_json(eb)


def run(args) -> int:
    data = ellipse_bias()
    print_table(ellipse_bias_table(data), args)
    emit_json(data, args.json)
    return 0
