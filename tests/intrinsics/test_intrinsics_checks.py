"""calibrate_intrinsics: the degenerate configurations and bad input it names, and outliers."""

import numpy as np
import pytest
from intrinsics_scenes import DIST_TRUE, K_TRUE, OPENCV_START, TSAI_START, board, project, views

from calib import calibrate_intrinsics
from calib.errors import DegenerateConfigurationError, InputError
from calib.intrinsics import parameter_names
from calib.targets import DetectedView
from calib.transforms import make_transform, matrix_from_rvec


def test_parameter_names_follow_the_contract_order():
    assert parameter_names("opencv", None) == ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
    assert parameter_names("opencv", "k3,k1") == ("fx", "fy", "cx", "cy", "k1", "k3")
    assert parameter_names("opencv", "k1,f") == ("fx", "fy", "k1")
    assert parameter_names("tsai", None) == ("f", "sx", "cx", "cy", "kappa1")
    assert parameter_names("tsai", "f,kappa1") == ("f", "kappa1")


@pytest.mark.parametrize("model, estimate, problem", [
    ("opencv", "k1,k7", "unknown term 'k7'"),
    ("opencv", "kappa1", "the opencv model has no term 'kappa1'"),
    ("tsai", "k1", "the tsai model has no term 'k1'"),
])
def test_unknown_terms_and_terms_the_model_lacks(model, estimate, problem):
    rng = np.random.default_rng(0)
    vs, _ = views("opencv", ["planar"] * 3, rng)
    with pytest.raises(InputError, match=problem):
        calibrate_intrinsics(vs, OPENCV_START, model=model, estimate=estimate)


def test_one_planar_view_cannot_give_the_centre():
    rng = np.random.default_rng(0)
    vs, _ = views("opencv", ["planar"], rng)
    with pytest.raises(DegenerateConfigurationError, match="1 planar view cannot determine .* at least 2 views"):
        calibrate_intrinsics(vs, OPENCV_START)
    # with the centre kept, one tilted view gives fx and fy
    vs, _ = views("opencv", ["planar"], rng, dist=np.zeros(5))
    res = calibrate_intrinsics(vs, OPENCV_START.replace(cx=650.0, cy=470.0), estimate="fx,fy")
    np.testing.assert_allclose([res.values["fx"], res.values["fy"]], [1100.0, 1090.0], rtol=1e-9)


def test_too_few_points_for_the_parameters():
    rng = np.random.default_rng(0)
    vs, _ = views("opencv", ["planar"] * 2, rng)
    few = [(p[[0, 1, 9, 10, 20]], uv[[0, 1, 9, 10, 20]]) for p, uv in vs]
    with pytest.raises(DegenerateConfigurationError, match=r"too few views: 2 views of 10 points give 20 residuals "
                       r"for 20 parameters \(8 intrinsics \+ 6 per view\); add views \(at least 3 views of 5 "
                       r"points are needed\)"):
        calibrate_intrinsics(few, OPENCV_START)


def _frontal_views(n, tilt_deg, rng):
    out = []
    for k in range(n):
        angle = np.radians(tilt_deg)
        R = matrix_from_rvec(np.array([angle, 0.0, 0.0])) @ matrix_from_rvec(np.array([0, 0, 0.3 * k]))
        T = make_transform(R, [rng.uniform(-50, 50), rng.uniform(-50, 50), 500.0 + 30 * k])
        p = board()
        out.append((p, project("opencv", T, p)))
    return out


def test_frontal_views_leave_f_unobservable():
    rng = np.random.default_rng(0)
    with pytest.raises(DegenerateConfigurationError, match="all 4 views are frontal .* tilt the target"):
        calibrate_intrinsics(_frontal_views(4, 0.0, rng), OPENCV_START)


def test_parallel_views_leave_f_and_the_centre_unobservable():
    rng = np.random.default_rng(0)
    with pytest.raises(DegenerateConfigurationError, match="all 4 views are parallel .* tilt the target in different"):
        calibrate_intrinsics(_frontal_views(4, 25.0, rng), OPENCV_START)


def test_tsai_sx_needs_a_non_coplanar_view():
    rng = np.random.default_rng(0)
    vs, _ = views("tsai", ["planar"] * 4, rng)
    with pytest.raises(DegenerateConfigurationError, match="Tsai's S_x needs a non-coplanar view"):
        calibrate_intrinsics(vs, TSAI_START, model="tsai")


def test_near_singular_system_gives_its_condition_number():
    """OpenCV's rational terms k4-k6 beside k1-k3 on four views of a narrow field: k1 and k4
    act alike (to first order only k1 - k4 is seen)."""
    rng = np.random.default_rng(7)
    dist = np.array([-0.12, 0.08, 4e-4, -3e-4, 0.01, 0.02, -0.01, 0.005])
    vs, _ = views("opencv", ["3d"] * 4, rng, dist=dist)
    with pytest.raises(DegenerateConfigurationError, match=r"near-singular \(condition number .*e\+1[4-9]\)") as e:
        calibrate_intrinsics(vs, OPENCV_START, estimate="k1,k2,p1,p2,k3,k4,k5,k6")
    assert e.value.condition_number > 1e14


def test_outlier_view_and_points_are_dropped_by_default_and_kept_when_asked():
    rng = np.random.default_rng(4)
    vs, _ = views("opencv", ["planar"] * 8, rng)
    noisy = [(p, uv + rng.normal(0, 0.2, uv.shape)) for p, uv in vs]
    p, uv = noisy[2]
    uv = uv.copy()
    uv[[5, 17]] += [[6.0, -4.0], [-5.0, 5.0]]
    noisy[2] = (p, uv)
    p, uv = noisy[5]
    noisy[5] = (p, np.roll(uv, 1, axis=0))  # each point given its neighbour's pixel: the whole view is wrong
    flagged = calibrate_intrinsics(noisy, OPENCV_START, robust=False)
    assert [v["view"] for v in flagged.rejected["views"]] == ["view 6"]
    assert flagged.rejected["dropped"] is False and len(flagged.views) == 8
    assert sum(len(v.uv_px) for v in flagged.views) == 8 * 63
    res = calibrate_intrinsics(noisy, OPENCV_START)
    assert [v["view"] for v in res.rejected["views"]] == ["view 6"]
    assert sorted((q["view"], q["point"]) for q in res.rejected["points"]) == [("view 3", 5), ("view 3", 17)]
    assert len(res.views) == 7 and len(res.views[2].uv_px) == 61 and 5 not in res.views[2].point_index
    # the same fit as without the view and the points
    p, uv = noisy[2]
    keep = [i for i in range(len(p)) if i not in (5, 17)]
    clean = calibrate_intrinsics([v for k, v in enumerate(noisy[:2]) if k != 5] + [(p[keep], uv[keep])] +
                                 [v for k, v in enumerate(noisy) if k > 2 and k != 5], OPENCV_START)
    assert np.max(np.abs(res.x - clean.x) / np.sqrt(res.covariance.diagonal())) < 1e-3  # in sigmas
    assert res.rms_px == pytest.approx(clean.rms_px, rel=1e-9)
    assert 0.15 < res.sigma_px < 0.25
    assert clean.rejected["views"] == [] and clean.rejected["points"] == []  # nothing else rejected
    summary = res.summary()
    assert "outliers dropped: 1 views, 2 points" in summary and "point 17" in summary and "view 6" in summary


def test_views_are_checked():
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="view 2"):
        calibrate_intrinsics([(board(), rng.uniform(0, 900, (63, 2))), (board(), rng.uniform(0, 900, (62, 2)))],
                             OPENCV_START)
    with pytest.raises(InputError, match="non-empty list"):
        calibrate_intrinsics([], OPENCV_START)
    with pytest.raises(InputError, match="calib.Camera"):
        calibrate_intrinsics([(board(), np.zeros((63, 2)))], "camera.yaml")
    with pytest.raises(DegenerateConfigurationError, match="view 1: its 5 points are collinear"):
        calibrate_intrinsics([(board()[:5], rng.uniform(0, 900, (5, 2)))] * 3, OPENCV_START)


def test_a_held_nonzero_distortion_term_is_warned_about():
    """A start camera with k3 (a previous calibration, say) and the default terms: k3 is held at
    that value and the result says so; estimated, or zero in the start camera, it is not."""
    rng = np.random.default_rng(11)
    vs, _ = views("opencv", ["planar"] * 6, rng)
    K = OPENCV_START.camera_matrix()
    with_k3 = type(OPENCV_START).from_camera_matrix(K, (0.0, 0.0, 0.0, 0.0, 0.05))
    held = calibrate_intrinsics(vs, with_k3, image_size=(1280, 960))
    assert held.values["k3"] == 0.05
    k3 = [w for w in held.warnings if w.startswith("k3")]
    assert len(k3) == 1 and k3[0].startswith("k3 is not estimated: held at the start camera's value 0.05")
    assert held.to_dict()["warnings"] == held.warnings
    for res in (calibrate_intrinsics(vs, with_k3, estimate="k1,k2,p1,p2,k3", image_size=(1280, 960)),
                calibrate_intrinsics(vs, OPENCV_START, image_size=(1280, 960))):
        assert not [w for w in res.warnings if w.startswith("k3")]


def test_the_image_size_warnings_and_errors():
    """The image size guessed from the start camera is warned about; one that disagrees with the
    views' images, or none at all without a start camera, is an error."""
    rng = np.random.default_rng(11)
    vs, _ = views("opencv", ["planar"] * 6, rng)
    guessed = calibrate_intrinsics(vs, OPENCV_START)
    assert guessed.image_size == (1280, 960)
    assert guessed.warnings[0].startswith("the image size 1280x960 is guessed as twice the start camera's centre")
    given = calibrate_intrinsics(vs, OPENCV_START, image_size=(1280, 960))
    assert not [w for w in given.warnings if "guessed" in w]
    np.testing.assert_array_equal(given.camera_matrix, guessed.camera_matrix)
    with pytest.raises(InputError, match="the image size is unknown"):
        calibrate_intrinsics(vs)
    with pytest.raises(InputError, match="the tsai model needs a start camera"):
        calibrate_intrinsics(vs, model="tsai", image_size=(1280, 960))
    with pytest.raises(InputError, match="image_size"):
        calibrate_intrinsics(vs, image_size=(1280, 0))
    imaged = [DetectedView(p, uv, f"v{k}", image_size=(1280, 960)) for k, (p, uv) in enumerate(vs)]
    with pytest.raises(InputError, match="the image size 640x480 is not that of the images \\(1280x960\\)"):
        calibrate_intrinsics(imaged, image_size=(640, 480))
    mixed = imaged[:-1] + [DetectedView(*vs[-1], "odd", image_size=(640, 480))]
    with pytest.raises(InputError, match="images of 2 sizes"):
        calibrate_intrinsics(mixed)


def test_no_start_camera_reaches_the_same_minimum():
    """Without a start camera, Zhang's start with the centre at the image's centre: noise-free views
    give the truth, and noisy ones the minimum reached from a start camera."""
    rng = np.random.default_rng(5)
    vs, _ = views("opencv", ["planar"] * 6, rng)
    exact = calibrate_intrinsics(vs, image_size=(1280, 960))
    np.testing.assert_allclose(exact.camera_matrix, K_TRUE, rtol=1e-9)
    np.testing.assert_allclose(exact.dist_coeffs[:4], DIST_TRUE[:4], rtol=1e-7)
    noisy = [(p, uv + rng.normal(0, 0.2, uv.shape)) for p, uv in vs]
    a = calibrate_intrinsics(noisy, image_size=(1280, 960))
    b = calibrate_intrinsics(noisy, OPENCV_START, image_size=(1280, 960))
    np.testing.assert_allclose(a.x[:8], b.x[:8], rtol=1e-8, atol=1e-12)
