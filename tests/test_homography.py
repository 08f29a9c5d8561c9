"""Homography template tracking and 3-D features (seed 004 II-B, eq. 16).

The frames are rendered here: a seeded procedural texture (smoothed noise at
three scales plus discs) is the object's planar face, pasted over a fainter
textured background and warped by a known homography. The tracker must
recover that homography, keep up with a moving object, and say so when it
cannot.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from handoverkit.errors import ConfigError, InputError, NotAvailableError
from handoverkit.perception.homography import (
    CameraIntrinsics,
    HomographyTracker,
    features_3d,
    features_from_homography,
    homography_problem,
)

cv2 = pytest.importorskip("cv2")

W, H = 320, 240  # px, the image size
X0, Y0, OW, OH = 100, 70, 120, 100  # the object's face in the reference image, px
ROI = (X0, Y0, OW, OH)


def _texture(height: int, width: int, seed: int) -> np.ndarray:
    """Smoothed uniform noise at three scales plus a few discs, ``uint8``."""
    rng = np.random.default_rng(seed)
    img = np.zeros((height, width))
    for cell, amp in ((32, 1.0), (8, 0.6), (2, 0.3)):
        small = rng.uniform(-1.0, 1.0, (height // cell + 3, width // cell + 3))
        size = (width + 3 * cell, height + 3 * cell)
        big = cv2.resize(small, size, interpolation=cv2.INTER_CUBIC)
        img += amp * big[cell : cell + height, cell : cell + width]
    img = (img - img.min()) / (img.max() - img.min()) * 200.0 + 25.0
    out = img.astype(np.uint8)
    for _ in range(6):
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        cv2.circle(out, centre, int(rng.integers(4, 15)), int(rng.integers(0, 256)), -1)
    return out


BACKGROUND = (_texture(H, W, 1).astype(float) * 0.3 + 90.0).astype(np.uint8)
OBJECT = _texture(OH, OW, 2)


def _T(x: float, y: float) -> np.ndarray:
    return np.array([[1.0, 0.0, x], [0.0, 1.0, y], [0.0, 0.0, 1.0]])


def _render(H_ref_cur: np.ndarray, noise_sigma: float = 0.0) -> np.ndarray:
    """The frame in which the object's face has moved by ``H_ref_cur`` (reference -> current)."""
    M = H_ref_cur @ _T(X0, Y0)  # object pixels -> current pixels
    face = cv2.warpPerspective(OBJECT.astype(np.float32), M, (W, H), flags=cv2.INTER_LINEAR)
    cover = cv2.warpPerspective(np.ones((OH, OW), np.float32), M, (W, H), flags=cv2.INTER_LINEAR)
    frame = cover * face + (1.0 - cover) * BACKGROUND
    if noise_sigma:
        frame = frame + np.random.default_rng(7).normal(0.0, noise_sigma, frame.shape)
    return frame.round().clip(0, 255).astype(np.uint8)


def _motion(angle_deg=0.0, scale=1.0, tx=0.0, ty=0.0, px=0.0, py=0.0) -> np.ndarray:
    """A rotation, scale and perspective about the face's centre, then a shift, px."""
    a = np.deg2rad(angle_deg)
    M = np.array(
        [
            [scale * np.cos(a), -scale * np.sin(a), tx],
            [scale * np.sin(a), scale * np.cos(a), ty],
            [px, py, 1.0],
        ]
    )
    c = (X0 + (OW - 1) / 2, Y0 + (OH - 1) / 2)
    return _T(*c) @ M @ _T(-c[0], -c[1])


REFERENCE = _render(np.eye(3))


def _corner_error(tracker: HomographyTracker, H_est: np.ndarray, H_true: np.ndarray) -> float:
    """Largest distance between the patch corners mapped by the estimate and the truth, px."""
    c = tracker.corners_ref_uv
    d = features_from_homography(H_est, c) - features_from_homography(H_true, c)
    return float(np.max(np.linalg.norm(d, axis=1)))


def _sequence(n: int) -> list[np.ndarray]:
    """A moving object: 2 px right, 1 px down, 0.5 deg and +0.2 % scale per frame."""
    return [_motion(0.5 * k, 1.0 + 0.002 * k, 2.0 * k, 1.0 * k, 1e-5 * k) for k in range(n)]


# --------------------------------------------------------------------------- tracking


@pytest.mark.parametrize(
    "H_true",
    [
        _motion(5.0, 1.05, 3.0, -2.0, 2e-4, -1e-4),
        _motion(-8.0, 0.95, -6.0, 4.0, -3e-4, 2e-4),
        _motion(3.0, 1.0, 10.0, 8.0),
        _motion(0.0, 1.1, 0.0, 0.0, 4e-4, 4e-4),
    ],
    ids=["rot5-scale105-persp", "rot-8-scale95-persp", "shift", "scale110-persp"],
)
def test_a_known_warp_is_recovered_from_the_identity(H_true):
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    result = tracker.track(_render(H_true))
    assert result.ok, result.reason
    assert result.reason == ""
    assert result.H[2, 2] == 1.0
    assert 0.99 < result.correlation <= 1.0
    err = _corner_error(tracker, result.H, H_true)
    assert err < 1.0
    # the template keeps clear of the face's edge, so no background bias: far under the spec
    assert err < 0.1
    np.testing.assert_allclose(
        result.corners_uv, features_from_homography(H_true, tracker.corners_ref_uv), atol=0.1
    )
    np.testing.assert_array_equal(tracker.H, result.H)


def test_the_reference_itself_gives_the_identity():
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    result = tracker.track(REFERENCE)
    assert result.ok
    np.testing.assert_allclose(result.H, np.eye(3), atol=1e-5)
    assert result.correlation == pytest.approx(1.0, abs=1e-6)


def test_a_moving_object_is_tracked_every_frame_with_warm_start():
    frames = _sequence(30)
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    errors = []
    for H_true in frames:
        result = tracker.track(_render(H_true))
        assert result.ok, result.reason
        errors.append(_corner_error(tracker, result.H, H_true))
    assert max(errors) < 1.0
    # the last frame is 58 px, 14.5 deg away: warm start is what makes that trackable
    cold = HomographyTracker(REFERENCE, roi=ROI).track(_render(frames[-1]))
    assert not cold.ok or _corner_error(tracker, cold.H, frames[-1]) > 1.0


def test_tracking_is_deterministic():
    frames = [_render(H) for H in _sequence(5)]
    a = [HomographyTracker(REFERENCE, roi=ROI).track(f).H for f in frames]
    b = [HomographyTracker(REFERENCE, roi=ROI).track(f).H for f in frames]
    np.testing.assert_array_equal(np.array(a), np.array(b))


def _lost_frame(kind: str, H_last: np.ndarray) -> np.ndarray:
    rng = np.random.default_rng(3)
    if kind == "noise":
        return rng.integers(0, 256, (H, W), dtype=np.uint8)
    if kind == "blank":
        return np.full((H, W), 128, dtype=np.uint8)
    if kind == "out_of_view":
        return _render(_T(400.0, 0.0) @ H_last)
    if kind == "drowned":  # the face is there, under noise: ECC converges, ZNCC stays low
        return _render(H_last, noise_sigma=150.0)
    raise AssertionError(kind)


@pytest.mark.parametrize(
    ("kind", "reason"),
    [
        ("noise", ""),
        ("blank", "ECC failed"),
        ("out_of_view", ""),
        ("drowned", "low correlation"),
    ],
)
def test_a_lost_track_is_reported_and_the_next_good_frame_recovers(kind, reason):
    frames = _sequence(8)
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    for H_true in frames[:6]:
        assert tracker.track(_render(H_true)).ok
    H_good = tracker.H
    lost = tracker.track(_lost_frame(kind, frames[5]))
    assert not lost.ok
    assert lost.reason != ""
    assert reason in lost.reason
    assert np.all(np.isnan(lost.H))
    assert np.all(np.isnan(lost.corners_uv))
    with pytest.raises(InputError):  # a lost H cannot slip into eq. (16)
        features_from_homography(lost.H, tracker.corners_ref_uv)
    np.testing.assert_array_equal(tracker.H, H_good)  # the next call starts from here
    assert tracker.n_lost == 1
    for H_true in frames[6:]:
        back = tracker.track(_render(H_true))
        assert back.ok, back.reason
        assert _corner_error(tracker, back.H, H_true) < 1.0


def test_a_corner_leaving_the_image_loses_the_track_until_it_comes_back():
    # the face's right edge (x = 219 in the reference) near the image's right edge (x = 319)
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    near = _T(96.0, 0.0)
    tracker.reset(near)
    assert tracker.track(_render(near)).ok
    past = _T(104.0, 2.0)
    result = tracker.track(_render(past))
    assert not result.ok
    assert "out of view" in result.reason
    assert np.isfinite(result.correlation)  # ECC itself converged: only the check caught it
    back = _T(97.0, 1.0)
    result = tracker.track(_render(back))
    assert result.ok, result.reason
    assert _corner_error(tracker, result.H, back) < 1.0


def test_reset_sets_the_warm_start():
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    H_true = _motion(10.0, 1.0, 60.0, 30.0)  # too far to find from the identity
    H0 = _motion(9.0, 1.0, 57.0, 28.0)
    tracker.reset(2.0 * H0)  # any scale: normalised
    np.testing.assert_allclose(tracker.H, H0)
    result = tracker.track(_render(H_true))
    assert result.ok, result.reason
    assert _corner_error(tracker, result.H, H_true) < 1.0
    tracker.reset()
    np.testing.assert_array_equal(tracker.H, np.eye(3))
    with pytest.raises(InputError):
        tracker.reset(np.zeros((3, 3)))
    with pytest.raises(InputError):
        tracker.reset(np.eye(2))
    with pytest.raises(InputError):
        tracker.reset(np.full((3, 3), np.nan))


def test_colour_and_float_images_track_like_grayscale():
    H_true = _motion(4.0, 1.03, 5.0, -3.0)
    gray = _render(H_true)
    results = {
        "gray": HomographyTracker(REFERENCE, roi=ROI).track(gray),
        "bgr": HomographyTracker(cv2.cvtColor(REFERENCE, cv2.COLOR_GRAY2BGR), roi=ROI).track(
            cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
        ),
        "float01": HomographyTracker(REFERENCE.astype(float) / 255.0, roi=ROI).track(
            gray.astype(float) / 255.0
        ),
        "uint16": HomographyTracker(REFERENCE.astype(np.uint16) * 256, roi=ROI).track(
            gray.astype(np.uint16) * 256
        ),
        "mixed": HomographyTracker(REFERENCE, roi=ROI).track(gray.astype(np.float32) * 0.5 + 3),
    }
    for name, r in results.items():
        assert r.ok, (name, r.reason)
        np.testing.assert_allclose(r.H, results["gray"].H, atol=1e-3, err_msg=name)


def test_bad_images_raise_input_errors():
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    with pytest.raises(InputError, match="expected"):
        tracker.track(np.zeros((H, W + 1), np.uint8))
    with pytest.raises(InputError, match="empty"):
        tracker.track(np.zeros((0, 0), np.uint8))
    with pytest.raises(InputError):
        tracker.track(np.zeros((H, W, 2), np.uint8))
    with pytest.raises(InputError):
        tracker.track(np.zeros((H, W), bool))
    bad = REFERENCE.astype(float)
    bad[5, 5] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        tracker.track(bad)
    with pytest.raises(InputError, match="empty"):
        HomographyTracker(np.zeros((0, W)), roi=None)
    with pytest.raises(InputError, match="texture"):
        HomographyTracker(np.full((H, W), 7, np.uint8), roi=ROI)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"levels": 0},
        {"levels": 2.0},
        {"iterations": 0},
        {"eps": 0.0},
        {"eps": float("nan")},
        {"min_correlation": 1.0},
        {"min_correlation": -0.1},
        {"max_scale": 1.0},
        {"gauss_filt_size": 4},
        {"gauss_filt_size": 0},
        {"roi": (300, 0, 40, 40)},
        {"roi": (0, 0, 5, 5)},
        {"roi": (0, 0, 10, 10)},
        {"roi": (1.5, 0, 40, 40)},
        {"roi": (0, 0, 40)},
    ],
)
def test_bad_parameters_raise_config_errors(kwargs):
    with pytest.raises(ConfigError, match="HomographyTracker"):
        HomographyTracker(REFERENCE, **{"roi": ROI, **kwargs})


def test_levels_are_capped_for_a_small_patch():
    assert HomographyTracker(REFERENCE, roi=ROI, levels=3).levels_used == 3
    small = HomographyTracker(REFERENCE, roi=(X0 + 20, Y0 + 20, 40, 40), levels=3)
    assert small.levels == 3
    assert small.levels_used < 3
    assert HomographyTracker(REFERENCE, roi=ROI, levels=1).levels_used == 1


def test_without_opencv_the_tracker_says_how_to_get_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)
    with pytest.raises(NotAvailableError, match=r"handoverkit\[vision\]"):
        HomographyTracker(REFERENCE, roi=ROI)
    # the numpy parts need no OpenCV
    assert features_from_homography(np.eye(3), np.zeros((1, 2))).shape == (1, 2)


def test_the_module_imports_without_opencv():
    code = (
        "import sys; sys.modules['cv2'] = None\n"
        "import handoverkit, handoverkit.perception.homography as h\n"
        "print(h.CameraIntrinsics.d435i_320x240().width)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "320"


# --------------------------------------------------------------------------- eq. (16)


def test_features_from_homography_is_the_projective_map():
    rng = np.random.default_rng(0)
    for _ in range(20):
        Hm = np.eye(3) + rng.normal(0.0, [[0.05, 0.05, 5.0], [0.05, 0.05, 5.0], [1e-4, 1e-4, 0]])
        pts = rng.uniform([0, 0], [W, H], (15, 2))
        direct = np.empty_like(pts)
        for i, (u, v) in enumerate(pts):
            x = Hm @ np.array([u, v, 1.0])
            direct[i] = x[:2] / x[2]  # mu = x[2]
        got = features_from_homography(Hm, pts)
        np.testing.assert_allclose(got, direct, rtol=0, atol=1e-9)
        np.testing.assert_allclose(features_from_homography(-3.0 * Hm, pts), direct, atol=1e-9)
        ocv = cv2.perspectiveTransform(pts[None].astype(np.float64), Hm)[0]
        np.testing.assert_allclose(got, ocv, atol=1e-9)
    batch = rng.uniform(0, 100, (2, 3, 2))
    assert features_from_homography(np.eye(3), batch).shape == (2, 3, 2)
    np.testing.assert_allclose(features_from_homography(np.eye(3), batch), batch)


def test_features_from_homography_rejects_bad_input():
    beyond = np.array([[1.0, 0, 0], [0, 1.0, 0], [-0.01, 0, 1.0]])  # line at infinity at u = 100
    with pytest.raises(InputError, match="infinity"):
        features_from_homography(beyond, np.array([[50.0, 0.0], [150.0, 0.0]]))
    with pytest.raises(InputError):
        features_from_homography(np.eye(2), np.zeros((1, 2)))
    with pytest.raises(InputError):
        features_from_homography(np.eye(3), np.zeros((1, 3)))
    with pytest.raises(InputError):
        features_from_homography(np.eye(3), np.array([[np.nan, 0.0]]))


def test_homography_problem_names_each_degeneracy():
    corners = np.array([[X0, Y0], [X0 + OW - 1, Y0], [X0 + OW - 1, Y0 + OH - 1], [X0, Y0 + OH - 1]])
    size = (W, H)
    assert homography_problem(np.eye(3), corners, size) == ""
    assert homography_problem(_motion(20.0, 1.2, 5.0, 5.0, 1e-4), corners, size) == ""
    cases = {
        "non-finite": np.full((3, 3), np.nan),
        "line at infinity": np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0 / 150, 0, 1.0]]),
        "mirrored": _T(2 * X0 + OW, 0.0) @ np.diag([-1.0, 1.0, 1.0]),
        "area": _motion(0.0, 0.2),
        "out of view": _T(150.0, 0.0),
    }
    for words, Hm in cases.items():
        assert words in homography_problem(Hm, corners, size), words
    assert "area" in homography_problem(_motion(0.0, 0.4), corners, size, max_scale=2.0)
    assert homography_problem(_motion(0.0, 0.4), corners, size, max_scale=3.0) == ""
    with pytest.raises(ConfigError):
        homography_problem(np.eye(3), corners, size, max_scale=1.0)
    with pytest.raises(InputError):
        homography_problem(np.eye(3), corners[:3], size)


# --------------------------------------------------------------------------- camera and depth

CAM = CameraIntrinsics.d435i_320x240()


def test_d435i_values_are_the_halved_640x480_ones():
    assert (CAM.fx, CAM.fy, CAM.cx, CAM.cy, CAM.width, CAM.height) == (
        307.5,
        307.5,
        160.0,
        120.0,
        320,
        240,
    )
    np.testing.assert_array_equal(CAM.K, [[307.5, 0, 160.0], [0, 307.5, 120.0], [0, 0, 1]])


def test_project_and_backproject_are_inverse():
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-0.5, 0.5, 200), rng.uniform(-0.4, 0.4, 200)])
    points = np.column_stack([p, rng.uniform(0.2, 3.0, 200)])
    uv = CAM.project(points)
    np.testing.assert_allclose(CAM.backproject(uv, points[:, 2]), points, rtol=0, atol=1e-9)
    uv2 = rng.uniform([0, 0], [W - 1, H - 1], (50, 2))
    z = rng.uniform(0.2, 3.0, 50)
    np.testing.assert_allclose(CAM.project(CAM.backproject(uv2, z)), uv2, rtol=0, atol=1e-9)
    # the optical axis goes through the principal point; x right, y down
    np.testing.assert_allclose(CAM.project(np.array([[0.0, 0.0, 1.0]])), [[160.0, 120.0]])
    right_down = CAM.project(np.array([[0.1, 0.1, 1.0]]))[0]
    assert right_down[0] > 160.0 and right_down[1] > 120.0
    assert CAM.project(points.reshape(10, 20, 3)).shape == (10, 20, 2)


def test_intrinsics_reject_bad_values():
    good = {"fx": 300.0, "fy": 300.0, "cx": 1.0, "cy": 1.0, "width": 4, "height": 3}
    CameraIntrinsics(**good)
    for bad in ({"fx": 0.0}, {"fy": -1.0}, {"cx": float("nan")}, {"width": 0}, {"height": 2.5}):
        with pytest.raises(ConfigError, match="CameraIntrinsics"):
            CameraIntrinsics(**{**good, **bad})
    with pytest.raises(InputError, match="z > 0"):
        CAM.project(np.array([[0.0, 0.0, -1.0]]))
    with pytest.raises(InputError):
        CAM.project(np.zeros((3, 2)))
    with pytest.raises(InputError):
        CAM.backproject(np.zeros((3, 2)), np.ones(2))
    with pytest.raises(InputError):
        CAM.backproject(np.zeros((3, 2)), np.zeros(3))


def _plane_depth() -> np.ndarray:
    """The depth of a tilted plane seen by CAM: ``1/z`` is affine in ``(u, v)``; here z itself."""
    v, u = np.mgrid[0:H, 0:W].astype(float)
    return 0.6 + 0.001 * u + 0.0005 * v  # m, affine in (u, v): bilinear sampling is exact


def test_features_3d_backprojects_sampled_depth():
    depth = _plane_depth()
    rng = np.random.default_rng(1)
    uv_int = rng.integers([0, 0], [W, H], (30, 2)).astype(float)
    points, valid = features_3d(uv_int, depth, CAM)
    assert valid.all()
    z = depth[uv_int[:, 1].astype(int), uv_int[:, 0].astype(int)]
    np.testing.assert_allclose(points, CAM.backproject(uv_int, z), atol=1e-12)
    np.testing.assert_allclose(CAM.project(points), uv_int, atol=1e-9)
    # nearest: a feature at (10.4, 20.6) reads pixel (10, 21)
    pts, ok = features_3d(np.array([[10.4, 20.6]]), depth, CAM)
    assert ok[0] and pts[0, 2] == depth[21, 10]
    # bilinear is exact on a depth affine in (u, v)
    uv = rng.uniform([0, 0], [W - 1, H - 1], (30, 2))
    pts, ok = features_3d(uv, depth, CAM, interpolation="bilinear")
    assert ok.all()
    np.testing.assert_allclose(pts[:, 2], 0.6 + 0.001 * uv[:, 0] + 0.0005 * uv[:, 1], atol=1e-12)
    # a RealSense z16 image in millimetres
    mm = np.round(depth * 1000).astype(np.uint16)
    pts_mm, ok = features_3d(uv_int, mm, CAM, depth_scale_m=0.001)
    assert ok.all()
    np.testing.assert_allclose(pts_mm, points, atol=1e-3)


def test_features_3d_masks_missing_depth():
    depth = _plane_depth()
    depth[50, 60] = np.nan
    depth[80, 90] = 0.0  # where a RealSense has no depth
    depth[100, 100] = np.inf
    uv = np.array(
        [[60.0, 50.0], [90.0, 80.0], [100.0, 100.0], [-1.0, 5.0], [5.0, 240.0], [30.0, 30.0]]
    )
    points, valid = features_3d(uv, depth, CAM)
    np.testing.assert_array_equal(valid, [False, False, False, False, False, True])
    assert np.all(np.isnan(points[~valid]))
    assert np.all(np.isfinite(points[valid]))
    # bilinear: a hole next to the feature invalidates it, depth is not blended across it
    near_hole = np.array([[59.5, 49.5], [58.0, 48.0]])
    _, ok = features_3d(near_hole, depth, CAM, interpolation="bilinear")
    np.testing.assert_array_equal(ok, [False, True])
    with pytest.raises(InputError, match="depth_image"):
        features_3d(uv, depth[:, :-1], CAM)
    with pytest.raises(InputError):
        features_3d(np.zeros((2, 3)), depth, CAM)
    with pytest.raises(ConfigError):
        features_3d(uv, depth, CAM, interpolation="cubic")
    with pytest.raises(ConfigError):
        features_3d(uv, depth, CAM, depth_scale_m=0.0)


def test_tracked_features_become_the_planes_3d_points():
    """Eq. (16) then depth: reference features land on the moved plane's true 3-D points."""
    rng = np.random.default_rng(2)
    ref_uv = rng.uniform([X0 + 10, Y0 + 10], [X0 + OW - 10, Y0 + OH - 10], (8, 2))
    H_true = _motion(6.0, 1.04, 8.0, -5.0, 1e-4)
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    result = tracker.track(_render(H_true))
    assert result.ok
    uv = features_from_homography(result.H, ref_uv)
    np.testing.assert_allclose(uv, features_from_homography(H_true, ref_uv), atol=0.1)
    depth = np.full((H, W), 0.45)  # a fronto-parallel face 45 cm away
    points, valid = features_3d(uv, depth, CAM, interpolation="bilinear")
    assert valid.all()
    truth = CAM.backproject(features_from_homography(H_true, ref_uv), np.full(8, 0.45))
    np.testing.assert_allclose(points, truth, atol=0.45 * 0.1 / CAM.fx + 1e-12)


def test_acquire_finds_the_patch_tens_of_pixels_from_its_prediction():
    H_true = _motion(4.0, 1.02, 30.0, -22.0)
    frame = _render(H_true)
    plain = HomographyTracker(REFERENCE, roi=ROI)
    plain.reset(np.eye(3))
    assert not plain.track(frame).ok or _corner_error(plain, plain.H, H_true) > 1.0
    tracker = HomographyTracker(REFERENCE, roi=ROI)
    assert tracker.acquire(frame, np.eye(3), search_px=40)
    assert _corner_error(tracker, tracker.H, H_true) < 0.3
    # Out of the search window: not found, and the track says so.
    far = _render(_motion(0.0, 1.0, 75.0, 0.0))
    assert not HomographyTracker(REFERENCE, roi=ROI).acquire(far, np.eye(3), search_px=10)
    with pytest.raises(ConfigError, match="search_px"):
        tracker.acquire(frame, np.eye(3), search_px=-1)


def test_a_template_from_another_image_tracks_in_frames_of_the_camera_size():
    # The template is the face alone (a texture or a scan), the frames the camera's.
    face_only = np.ascontiguousarray(REFERENCE[Y0 : Y0 + OH, X0 : X0 + OW])
    tracker = HomographyTracker(face_only, roi=(0, 0, OW, OH), image_size=(W, H))
    H_true = _motion(2.0, 1.0, 4.0, 3.0)
    tracker.reset(H_true @ _T(X0, Y0) @ _T(1.5, -1.0))  # from 2 px off
    res = tracker.track(_render(H_true))
    assert res.ok, res.reason
    d = res.corners_uv - features_from_homography(H_true @ _T(X0, Y0), tracker.corners_ref_uv)
    assert float(np.max(np.linalg.norm(d, axis=1))) < 0.3
    with pytest.raises(InputError, match="image_size"):
        tracker.track(face_only)
    with pytest.raises(ConfigError, match="image_size"):
        HomographyTracker(face_only, roi=(0, 0, OW, OH), image_size=(0, 240))
