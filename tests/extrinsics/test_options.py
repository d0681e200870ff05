"""A view's options (:class:`calib.extrinsics.ViewOptions`): built and checked once, the default
method "refined", and the plain and robust solves running the same stages on them."""

from __future__ import annotations

import numpy as np
import pytest

from calib import InputError, solve_extrinsics
from calib.extrinsics import ViewOptions, ransac_extrinsics, solve_pose
from calib.extrinsics.options import START_LINES_PER_POINT
from calib.extrinsics.pose import linear, linear_result, prepare, refine_pose, solve_prepared
from calib_synth.scenes import make_scene


def _scene(coplanar=False, seed=3):
    return make_scene(np.random.default_rng(seed), n_points=40, noise_px=0.3, coplanar=coplanar)


def _same(a, b):
    np.testing.assert_array_equal(a.world_from_camera, b.world_from_camera)
    np.testing.assert_array_equal(a.residuals_px, b.residuals_px)
    assert (a.method, a.focal_length_mm, a.sx, a.rms_px, a.warnings) == (b.method, b.focal_length_mm, b.sx,
                                                                          b.rms_px, b.warnings)


@pytest.mark.parametrize("coplanar", [False, True])
def test_the_default_method_is_refined(coplanar):
    s = _scene(coplanar)
    default = solve_extrinsics(s.p_world, s.uv_px, s.camera)
    _same(default, solve_extrinsics(s.p_world, s.uv_px, s.camera, method="refined"))
    assert default.method == "refined" and default.uncertainty is not None
    assert solve_extrinsics(s.p_world, s.uv_px, s.camera, method="linear").method == "linear"
    _same(solve_pose(s.p_world, s.uv_px, s.camera), default)  # the other doors follow it
    assert ransac_extrinsics(s.p_world, s.uv_px, s.camera).method == "refined"


def test_build_resolves_the_defaults_once():
    s = _scene()
    tsai = s.camera  # a tsai camera: f is a nominal start, estimated
    o = ViewOptions.build(tsai)
    assert (o.method, o.fix_focal, o.focal_mm, o.pairs, o.estimate) == ("refined", False, None,
                                                                         START_LINES_PER_POINT, ())
    assert o.linear_fix_sx  # the refinement holds S_x unless it estimates it: so does its start
    assert not ViewOptions.build(tsai, estimate="sx").linear_fix_sx
    lin = ViewOptions.build(tsai, method="linear")
    assert lin.pairs is None and not lin.linear_fix_sx  # the linear default depends on the number of points
    kept = ViewOptions.build(tsai, fix_focal=True)
    assert kept.fix_focal and kept.focal_mm == tsai.focal_mm
    # "f" in estimate means f free; the rest is checked and ordered once
    o = ViewOptions.build(tsai, fix_focal=None, estimate="f,center,sx,sx")
    assert (o.fix_focal, o.estimate) == (False, ("center", "sx"))


@pytest.mark.parametrize("keywords, message", [
    (dict(method="best"), "unknown method 'best'"),
    (dict(method="linear", estimate=("sx",)), "needs method='refined'"),
    (dict(estimate=("tilt",)), "cannot estimate 'tilt'"),
    (dict(fix_focal=True, estimate=("f",)), "contradict"),
    (dict(threshold_px=0.0), "threshold_px"),
])
def test_build_names_the_bad_option(keywords, message):
    with pytest.raises(InputError, match=message):
        ViewOptions.build(_scene().camera, **keywords)


def test_build_refuses_a_camera_that_is_not_one():
    with pytest.raises(InputError, match="calib.Camera"):
        ViewOptions.build({"model": "tsai"})


@pytest.mark.parametrize("method", ["linear", "refined"])
@pytest.mark.parametrize("coplanar", [False, True])
def test_the_three_stages_are_the_solve(method, coplanar):
    s = _scene(coplanar)
    options = ViewOptions.build(s.camera, method=method)
    p, uv = prepare(s.p_world.tolist(), s.uv_px.tolist())
    start = linear(p, uv, s.camera, options)
    staged = (refine_pose if method == "refined" else linear_result)(start, p, uv, s.camera, options)
    _same(staged, solve_extrinsics(s.p_world, s.uv_px, s.camera, method=method))
    _same(staged, solve_prepared(p, uv, s.camera, options))
