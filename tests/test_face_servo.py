"""FaceServo (controllers/vision.py): tracking a textured face and servoing onto it.

The frames are synthesised exactly: the face's texture warped by the
homography of the true pose (``TexturedFace.homography_to_camera``) and the
depth of the face's plane along each pixel's ray, so these tests check the
servo loop (tracking, plane fit, features, eq. 14-15, the EKF) against known
answers without a renderer. A kinematic camera follows the commanded twist
exactly; the rendered closed loop is tested with the simulator elsewhere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from handoverkit.control.visual_servo import VisualServoParams  # noqa: E402
from handoverkit.controllers.vision import FaceServo, FaceServoParams  # noqa: E402
from handoverkit.errors import ConfigError  # noqa: E402
from handoverkit.objects import OBJECTS  # noqa: E402
from handoverkit.party import CameraFrame  # noqa: E402
from handoverkit.perception.textures import textured_face  # noqa: E402
from handoverkit.scenario import DEFAULT_EYE_IN_HAND  # noqa: E402
from handoverkit.spatial import (  # noqa: E402
    integrate_quat,
    matrix_from_quat,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_mul,
    rotate,
)

CAMERA = DEFAULT_EYE_IN_HAND  # the robot's camera in vision runs
BOX = OBJECTS["box-large"]
FACE = textured_face(BOX)
TEXTURE = FACE.texture()
# The h2r robot's grasp: TCP on the receiver grasp point, approach +x, closing y.
Q_OBJ_TCP = quat_from_matrix(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))
P_OBJ_TCP = np.asarray(BOX.grasp_offset_receiver, dtype=float)
DT = 1.0 / 60.0


def _servo(**kw):
    return FaceServo(CAMERA, FACE, P_OBJ_TCP, Q_OBJ_TCP, FaceServoParams(**kw))


def _cam_pose(p_tcp, q_tcp):
    return p_tcp + rotate(q_tcp, CAMERA.p_tcp_cam), quat_mul(q_tcp, CAMERA.q_tcp_cam)


def _frame(t, p_obj, q_obj, p_tcp, q_tcp):
    """The exact image and depth of the face seen from the TCP pose, object at (p_obj, q_obj)."""
    k = CAMERA.intrinsics
    p_cam, q_cam = _cam_pose(p_tcp, q_tcp)
    Rwc = matrix_from_quat(q_cam)
    R_cam_obj = Rwc.T @ matrix_from_quat(q_obj)
    p_cam_obj = Rwc.T @ (p_obj - p_cam)
    H = FACE.homography_to_camera(k.K, R_cam_obj, p_cam_obj)
    rgb = cv2.warpPerspective(TEXTURE, H, (k.width, k.height), borderValue=(90, 90, 90))
    mask = cv2.warpPerspective(np.ones(TEXTURE.shape[:2], np.uint8), H, (k.width, k.height))
    n = R_cam_obj @ FACE.normal
    c = R_cam_obj @ FACE.centre + p_cam_obj
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    rays_n = ((u - k.cx) / k.fx) * n[0] + ((v - k.cy) / k.fy) * n[1] + n[2]
    z = (n @ c) / rays_n
    depth = np.where(mask > 0, z, 1.5).astype(np.float32)
    return CameraFrame(t, rgb, depth, p_cam, q_cam)


def _goal_tcp(p_obj, q_obj):
    return p_obj + rotate(q_obj, P_OBJ_TCP), quat_mul(q_obj, Q_OBJ_TCP)


def _closed_loop(servo, p_tcp, q_tcp, obj_motion, seconds, start_obj=None):
    """Kinematic camera: the TCP follows the commanded twist exactly; returns per-frame logs."""
    p_obj0, q_obj0 = obj_motion(0.0)
    pred = start_obj if start_obj is not None else (p_obj0, q_obj0)
    assert servo.start(_frame(0.0, p_obj0, q_obj0, p_tcp, q_tcp), *pred)
    errors, ffs = [], []
    for i in range(round(seconds / DT)):
        t = i * DT
        p_obj, q_obj = obj_motion(t)
        step = servo.update(_frame(t, p_obj, q_obj, p_tcp, q_tcp))
        assert not step.lost, step.track.reason if step.track else "lost"
        errors.append(step.command.error_norm)
        ffs.append(step.command.twist_ff_cam.copy())
        v, w = step.twist_world[:3], step.twist_world[3:]
        p_tcp = p_tcp + v * DT
        q_tcp = integrate_quat(q_tcp, w, DT)
    return np.array(errors), np.array(ffs), p_tcp, q_tcp


def _static(p, q):
    return lambda t: (p, q)


P_OBJ = np.array([0.8, 0.0, 1.0])
Q_OBJ = np.array([1.0, 0.0, 0.0, 0.0])


def test_features_at_the_grasp_pose_are_the_target():
    servo = _servo()
    p_tcp, q_tcp = _goal_tcp(P_OBJ, Q_OBJ)
    frame = _frame(0.0, P_OBJ, Q_OBJ, p_tcp, q_tcp)
    assert servo.start(frame, P_OBJ, Q_OBJ)
    step = servo.update(frame)
    assert step.measured and step.track.ok
    np.testing.assert_allclose(step.command.error.reshape(4, 3), 0.0, atol=1e-3)
    assert step.command.converged


def test_target_features_are_on_the_face_in_front_of_the_camera():
    servo = _servo()
    s = servo.s_target
    assert s.shape == (4, 3)
    assert np.all(s[:, 2] > 0.05)  # in front of the camera
    # The four corners span a rectangle on the face, seen square-on: equal depths.
    np.testing.assert_allclose(s[:, 2], s[0, 2], atol=1e-9)
    k = CAMERA.intrinsics
    uv = k.project(s)
    assert np.all((uv >= 0) & (uv <= [k.width - 1, k.height - 1]))


def test_static_object_error_decays_at_rate_lambda():
    servo = _servo()
    p_goal, q_goal = _goal_tcp(P_OBJ, Q_OBJ)
    q0 = quat_mul(quat_from_axis_angle(np.array([0.0, 0.0, math.radians(6.0)])), q_goal)
    p0 = p_goal + np.array([-0.08, 0.02, -0.015])
    errors, _, p_end, _ = _closed_loop(servo, p0, q0, _static(P_OBJ, Q_OBJ), 5.0)
    lam = servo.params.servo.lambda_gain
    i1, i2 = round(0.5 / DT), round(2.5 / DT)
    rate = math.log(errors[i1] / errors[i2]) / (2.0)
    assert rate == pytest.approx(lam, rel=0.15)
    assert errors[-1] < servo.params.servo.eps_vs
    assert np.linalg.norm(p_end - p_goal) < 0.004


def test_ekf_removes_the_lag_of_a_moving_object():
    v_obj = np.array([0.0, 0.015, 0.0])  # 1.5 cm/s sideways

    def moving(t):
        return P_OBJ + v_obj * t, Q_OBJ

    p_goal, q_goal = _goal_tcp(P_OBJ, Q_OBJ)
    with_ekf, ff, _, _ = _closed_loop(_servo(), p_goal.copy(), q_goal, moving, 8.0)
    without, _, _, _ = _closed_loop(_servo(use_ekf=False), p_goal.copy(), q_goal, moving, 8.0)
    lam = VisualServoParams().lambda_gain
    # Without the EKF each point lags by |v| / lambda: the norm over 4 points is twice that.
    lag = 2 * np.linalg.norm(v_obj) / lam
    assert np.mean(without[-60:]) == pytest.approx(lag, rel=0.2)
    assert np.mean(with_ekf[-60:]) < 0.25 * np.mean(without[-60:])
    # The disturbance estimate carries the motion: -v_d_hat is the object's velocity in the camera.
    v_cam = matrix_from_quat(_cam_pose(p_goal, q_goal)[1]).T @ v_obj
    np.testing.assert_allclose(ff[-30:, :3].mean(axis=0), v_cam, atol=0.008)


def test_track_starts_from_an_offset_prediction():
    servo = _servo()
    p_goal, q_goal = _goal_tcp(P_OBJ, Q_OBJ)
    p0 = p_goal + np.array([-0.1, 0.0, 0.0])
    wrong = P_OBJ + np.array([0.0, 0.012, -0.01])  # the tracked hand is off by ~1.5 cm
    errors, _, _, _ = _closed_loop(servo, p0, q_goal, _static(P_OBJ, Q_OBJ), 0.5, (wrong, Q_OBJ))
    assert errors[-1] < errors[0]


def test_a_patch_out_of_view_does_not_start():
    servo = _servo()
    p_tcp, q_tcp = _goal_tcp(P_OBJ, Q_OBJ)
    frame = _frame(0.0, P_OBJ, Q_OBJ, p_tcp, q_tcp)
    assert not servo.start(frame, P_OBJ + np.array([0.0, 0.5, 0.0]), Q_OBJ)
    assert not servo.started


def test_lost_track_is_reported():
    servo = _servo(lost_after_s=0.05)
    p_tcp, q_tcp = _goal_tcp(P_OBJ, Q_OBJ)
    assert servo.start(_frame(0.0, P_OBJ, Q_OBJ, p_tcp, q_tcp), P_OBJ, Q_OBJ)
    assert not servo.update(_frame(0.0, P_OBJ, Q_OBJ, p_tcp, q_tcp)).lost
    k = CAMERA.intrinsics
    blank = CameraFrame(
        0.0,
        np.full((k.height, k.width, 3), 90, np.uint8),
        np.zeros((k.height, k.width), np.float32),
        *_cam_pose(p_tcp, q_tcp),
    )
    steps = []
    for i in range(1, 6):
        f = CameraFrame(i * DT, blank.rgb, blank.depth_m, blank.p_world_cam, blank.q_world_cam)
        steps.append(servo.update(f))
    assert not steps[0].measured
    assert steps[-1].lost and np.all(steps[-1].twist_world == 0)


def test_an_occluded_corner_does_not_move_the_features():
    servo = _servo()
    p_tcp, q_tcp = _goal_tcp(P_OBJ, Q_OBJ)
    frame = _frame(0.0, P_OBJ, Q_OBJ, p_tcp, q_tcp)
    assert servo.start(frame, P_OBJ, Q_OBJ)
    clean = servo.features(frame, servo.tracker.track(frame.rgb))
    depth = frame.depth_m.copy()
    u, v = servo.tracker.corners_ref_uv[0]
    corner = servo.tracker.H @ np.array([u, v, 1.0])
    cu, cv = (corner[:2] / corner[2]).astype(int)
    depth[max(cv - 25, 0) : cv + 25, max(cu - 25, 0) : cu + 25] -= 0.04  # a finger 4 cm nearer
    occluded = CameraFrame(0.0, frame.rgb, depth, frame.p_world_cam, frame.q_world_cam)
    s = servo.features(occluded, servo.tracker.track(frame.rgb))
    np.testing.assert_allclose(s, clean, atol=1e-3)


def test_defaults_and_bad_params():
    p = FaceServoParams()
    assert p.servo == VisualServoParams() and p.use_ekf is True
    assert (p.roi_margin, p.plane_outlier_m, p.min_plane_points) == (0.15, 0.005, 6)
    assert (p.lost_after_s, p.max_speed_mps, p.max_rate_radps) == (0.3, 0.3, 1.0)
    assert (p.search_px, p.standoff_m, p.min_correlation) == (40, 0.0, 0.75)
    for bad in (
        {"roi_margin": 0.6},
        {"use_ekf": 1},
        {"min_plane_points": 2},
        {"max_speed_mps": float("nan")},
    ):
        with pytest.raises(ConfigError):
            FaceServoParams(**bad)


def test_a_grasp_that_does_not_see_the_face_is_refused():
    away = quat_mul(Q_OBJ_TCP, quat_from_axis_angle(np.array([math.pi, 0.0, 0.0])))
    with pytest.raises(ConfigError, match=r"behind the camera|too little"):
        FaceServo(CAMERA, FACE, P_OBJ_TCP, away)


def test_step_needs_start():
    with pytest.raises(RuntimeError, match="start"):
        _servo().update(_frame(0.0, P_OBJ, Q_OBJ, *_goal_tcp(P_OBJ, Q_OBJ)))


# -- haptic-fsm with a camera ------------------------------------------------------


def _fsm_context(role, obj=BOX):
    from handoverkit.controllers import ControllerContext
    from handoverkit.hands import HandParams
    from handoverkit.scenario import Q_WORLD_ROBOT_HAND

    return ControllerContext(
        role=role,
        object=obj,
        hand=HandParams.franka(),
        dt_s=0.001,
        start_pos=np.array([0.35, 0.0, 0.95]),
        start_quat=np.array(Q_WORLD_ROBOT_HAND),
        retract_pos=np.array([0.30, 0.0, 0.95]),
        t_go_s=0.8,
        camera=CAMERA,
    )


def test_haptic_fsm_with_a_camera_servoes_as_receiver_and_waits_for_the_sign():
    from handoverkit.controllers.haptic_fsm import HapticFsmController, HapticFsmParams
    from handoverkit.party import Role
    from handoverkit.perception.cues import CueKind
    from handoverkit.perception.gestures import VisibleScriptedGestureSource

    p = HapticFsmParams()
    assert (p.h2r_sign, p.r2h_sign, p.level_rate_radps) == ("turn left", "turn right", 0.5)
    assert p.vision_pregrasp_m == 0.12
    assert p.vision == FaceServoParams()
    receiver = HapticFsmController(_fsm_context(Role.RECEIVER))
    assert isinstance(receiver.vision, FaceServo)
    assert isinstance(receiver.cues, VisibleScriptedGestureSource)
    assert receiver.cues.kind is CueKind.H2R and receiver.cues.show_at_s == 0.8
    giver = HapticFsmController(_fsm_context(Role.GIVER))
    assert giver.vision is None and giver.cues.kind is CueKind.R2H
    # The servo's target is the grasp the machine aims at without a camera.
    fsm = receiver
    np.testing.assert_allclose(
        fsm.vision.s_target,
        FaceServo(
            CAMERA, FACE, np.asarray(BOX.grasp_offset_receiver) - fsm._axis * fsm._standoff,
            fsm._q_hand,
        ).s_target,
    )  # fmt: skip


def test_haptic_fsm_vision_needs_a_textured_face():
    from handoverkit.controllers.haptic_fsm import HapticFsmController
    from handoverkit.party import Role

    with pytest.raises(ConfigError, match="textured planar face"):
        HapticFsmController(_fsm_context(Role.RECEIVER, OBJECTS["bottle"]))


def test_a_standoff_servoes_short_of_the_grasp_along_the_approach():
    near, far = _servo(), _servo(standoff_m=0.08)
    # The approach axis is the camera's optical axis: the face is 8 cm farther
    # (the patch is the part seen from there, so its corners differ).
    np.testing.assert_allclose(far.s_target[:, 2], near.s_target[0, 2] + 0.08, atol=1e-12)
    with pytest.raises(ConfigError):
        FaceServoParams(standoff_m=-0.01)
