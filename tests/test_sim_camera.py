"""The eye-in-hand RGB-D camera: optics, depth, the textured face, timing, honesty of the loop.

The renders come from MuJoCo's offscreen renderer in a child process
(:class:`~handoverkit.sim.camera.CameraRenderer`); the tests that need one
skip, saying why, only where no OpenGL context can be made at all.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing

import mujoco
import numpy as np
import pytest

from handoverkit.errors import ConfigError, InputError, NotAvailableError
from handoverkit.hands import get_hand
from handoverkit.objects import OBJECTS
from handoverkit.party import CameraFrame, Command, Observation, Role
from handoverkit.perception.gestures import EyeInHandCamera
from handoverkit.perception.homography import CameraIntrinsics
from handoverkit.perception.textures import textured_face
from handoverkit.runner import RunOptions, build_config, build_world
from handoverkit.scenario import DEFAULT_EYE_IN_HAND, Q_WORLD_ROBOT_HAND, ScenarioConfig
from handoverkit.sim import camera as sim_camera
from handoverkit.sim import scene as sim_scene
from handoverkit.sim import world as sim_world
from handoverkit.sim.arm import Arm
from handoverkit.sim.camera import CameraRenderer, add_eye_in_hand_camera, add_pinhole_camera
from handoverkit.sim.objects import FACE_OFFSET_M, add_object
from handoverkit.sim.panda import add_panda
from handoverkit.sim.scene import RobotBodySpec
from handoverkit.sim.sensors import (
    CameraSensorParams,
    CameraStream,
    SensorsConfig,
    corrupt_camera_frame,
)
from handoverkit.spatial import matrix_from_quat, quat_mul, rotate

PERIOD_S = 1.0 / 60.0
NOISELESS = CameraSensorParams(rgb_noise_std=0.0, depth_noise_a_m=0.0, depth_noise_b_per_m=0.0)
# Deliberately off-centre and anisotropic, so a swapped axis or a half-pixel
# error in the principal point shows.
ODD_INTRINSICS = CameraIntrinsics(fx=300.0, fy=320.0, cx=150.3, cy=131.7, width=320, height=240)


def _flat_lighting(spec: mujoco.MjSpec) -> None:
    """Only a white ambient headlight: every geom renders in exactly its colour."""
    spec.visual.headlight.ambient = [1.0, 1.0, 1.0]
    spec.visual.headlight.diffuse = [0.0, 0.0, 0.0]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]


# ------------------------------------------------------------------ parameters


def test_every_default_is_pinned():
    p = CameraSensorParams()
    assert p.rate_hz == 60.0  # seed 004 IV
    assert p.latency_s is None and p.delivery_delay_s == pytest.approx(1.0 / 60.0)
    assert p.period_s == pytest.approx(1.0 / 60.0)
    assert (p.depth_noise_a_m, p.depth_noise_b_per_m) == (0.001, 0.0025)
    assert float(p.depth_noise_std_m(2.0)) == pytest.approx(0.011)  # 0.55 % at 2 m
    assert (p.min_depth_m, p.max_depth_m) == (0.07, 10.0)
    assert p.rgb_noise_std == 2.0
    assert SensorsConfig().camera == CameraSensorParams()
    assert CameraSensorParams(rate_hz=30.0).delivery_delay_s == pytest.approx(1.0 / 30.0)
    assert CameraSensorParams(latency_s=0.05).delivery_delay_s == 0.05
    cam = DEFAULT_EYE_IN_HAND
    np.testing.assert_allclose(cam.p_tcp_cam, (-0.08, 0.0, -0.16))
    np.testing.assert_allclose(cam.q_tcp_cam, (math.sqrt(0.5), 0.0, 0.0, -math.sqrt(0.5)))
    assert cam.intrinsics == CameraIntrinsics.d435i_320x240()
    assert ScenarioConfig().vision is False
    assert RobotBodySpec.__dataclass_fields__["camera"].default is None
    assert FACE_OFFSET_M == 2e-4


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rate_hz": 0.0},
        {"rate_hz": -60.0},
        {"rate_hz": math.inf},
        {"rate_hz": True},
        {"latency_s": -0.01},
        {"latency_s": math.nan},
        {"depth_noise_a_m": -1e-3},
        {"depth_noise_b_per_m": -1.0},
        {"min_depth_m": -0.1},
        {"max_depth_m": 0.0},
        {"min_depth_m": 2.0, "max_depth_m": 1.0},
        {"rgb_noise_std": -1.0},
        {"rgb_noise_std": 300.0},
        {"rgb_noise_std": "2"},
    ],
)
def test_bad_camera_params_raise(kwargs):
    with pytest.raises(ConfigError, match="CameraSensorParams"):
        CameraSensorParams(**kwargs)


def test_vision_config_is_checked_and_mounts_the_default_camera():
    with pytest.raises(ConfigError, match="vision"):
        ScenarioConfig(scenario="r2r", vision=True)
    with pytest.raises(ConfigError, match="vision"):
        ScenarioConfig(scenario="h2r", vision="yes")
    with pytest.raises(ConfigError, match="EyeInHandCamera"):
        RobotBodySpec(
            "robot", (0, 0, 0), (1, 0, 0, 0), get_hand("wsg50"), (0.35, 0, 0.95),
            Q_WORLD_ROBOT_HAND, camera="d435i",
        )  # fmt: skip
    world = build_world(build_config(RunOptions(scenario="h2r", overrides={"vision": True})))
    spec = world.scene.spec.body("robot")
    assert isinstance(spec, RobotBodySpec) and spec.camera is DEFAULT_EYE_IN_HAND
    assert world.scene.bodies["robot"].camera_name == "robot/eye_in_hand"


# ------------------------------------------------------------------ the sensor model


def test_corrupt_camera_frame_range_and_noise_figures():
    p = CameraSensorParams()
    depth = np.full((200, 300), 1.0, dtype=np.float32)
    depth[:, :50] = 0.05  # nearer than min_depth_m
    depth[:, 50:100] = 12.0  # farther than max_depth_m
    depth[:, 100:200] = 3.0
    rgb = np.full((200, 300, 3), 100, dtype=np.uint8)
    rgb[0, 0] = (0, 255, 3)
    rgb_n, depth_n = corrupt_camera_frame(rgb, depth, p, np.random.default_rng(0))
    assert rgb_n.dtype == np.uint8 and depth_n.dtype == np.float32
    assert np.all(depth_n[:, :100] == 0.0)
    for z, cols in ((3.0, slice(100, 200)), (1.0, slice(200, 300))):
        err = depth_n[:, cols].astype(float) - z
        assert abs(err.mean()) < 3 * float(p.depth_noise_std_m(z)) / math.sqrt(err.size)
        assert err.std() == pytest.approx(float(p.depth_noise_std_m(z)), rel=0.02)
    levels = rgb_n[1:].astype(float) - 100.0
    # The rounded noise: sigma^2 plus the rounding's 1/12.
    assert levels.std() == pytest.approx(math.sqrt(4.0 + 1.0 / 12.0), rel=0.02)
    assert abs(levels.mean()) < 0.02
    assert rgb_n[0, 0, 1] <= 255 and rgb_n.min() >= 0  # clipped, not wrapped
    again = corrupt_camera_frame(rgb, depth, p, np.random.default_rng(0))
    assert np.array_equal(again[0], rgb_n) and np.array_equal(again[1], depth_n)
    clean_rgb, clean_depth = corrupt_camera_frame(rgb, depth, p, None)
    assert np.array_equal(clean_rgb, rgb)
    assert np.array_equal(clean_depth[:, 100:], depth[:, 100:]) and not clean_depth[:, :100].any()


class _FakeSource:
    """A renderer stand-in: frame ``i`` is an image full of ``i``."""

    def __init__(self) -> None:
        self.requests: list[tuple[int, float, int | None]] = []

    def request(self, index: int, qpos: np.ndarray, noise_seed: int | None = None) -> None:
        self.requests.append((index, float(qpos[0]), noise_seed))

    def result(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        return np.full((2, 2, 3), index, np.uint8), np.full((2, 2), float(index), np.float32)


def test_camera_stream_captures_on_its_grid_and_delivers_one_period_later():
    src = _FakeSource()
    stream = CameraStream(CameraSensorParams(), np.random.default_rng(1))
    assert not stream.due(0.0)  # no source attached: no frames
    stream.reset(0.0, src)
    seen: list[tuple[float, CameraFrame | None]] = []
    for k in range(120):
        t = 0.001 * k
        if stream.due(t):
            stream.capture(t, np.array([t]), np.zeros(3), np.array([1.0, 0, 0, 0]))
        seen.append((t, stream.read(t)))
    stamps = [t for _, t, _ in src.requests]
    # Captures on the first tick at or after each k / 60 s (the grid does not drift).
    expected = [math.ceil(k * PERIOD_S / 0.001 - 1e-6) * 0.001 for k in range(8)]
    np.testing.assert_allclose(stamps, expected, atol=1e-12)
    assert len({s for _, _, s in src.requests}) == len(stamps)  # a fresh noise seed each
    last = None
    for t, frame in seen:
        arrived = [s for s in stamps if s + PERIOD_S <= t + 1e-9]
        if not arrived:
            assert frame is None
            continue
        assert frame is not None and frame.stamp_s == pytest.approx(arrived[-1])
        assert int(frame.rgb[0, 0, 0]) == stamps.index(frame.stamp_s)
        if last is not None and frame.stamp_s == last.stamp_s:
            assert frame is last  # the same object until the next frame
        last = frame


# ------------------------------------------------------------------ optics


@pytest.fixture(scope="module")
def optics_rig():
    """A Panda with an eye-in-hand camera of odd intrinsics, coloured markers and a wall in view."""
    cam = EyeInHandCamera(
        p_tcp_cam=DEFAULT_EYE_IN_HAND.p_tcp_cam,
        q_tcp_cam=DEFAULT_EYE_IN_HAND.q_tcp_cam,
        intrinsics=ODD_INTRINSICS,
    )
    spec = mujoco.MjSpec()
    _flat_lighting(spec)
    handles = add_panda(spec, prefix="robot/", hand=get_hand("wsg50"))
    add_eye_in_hand_camera(spec, handles, cam, "robot/eye")
    markers = {
        "red": ((0.80, 0.00, 1.03), (1, 0, 0)),
        "green": ((0.70, 0.15, 1.12), (0, 1, 0)),
        "blue": ((0.75, -0.20, 0.90), (0, 0, 1)),
        "yellow": ((0.60, -0.10, 1.15), (1, 1, 0)),
        "magenta": ((0.90, 0.25, 0.86), (1, 0, 1)),
    }
    for name, (pos, colour) in markers.items():
        spec.worldbody.add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.012, 0, 0], pos=list(pos),
            rgba=[*colour, 1.0], contype=0, conaffinity=0,
        )  # fmt: skip
    # A wall facing the camera, its front face at x = 1.0, not filling the view.
    spec.worldbody.add_geom(
        name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.01, 0.3, 0.2], pos=[1.01, 0, 1.0],
        rgba=[0.5, 0.5, 0.5, 1], contype=0, conaffinity=0,
    )  # fmt: skip
    model = spec.compile()
    data = mujoco.MjData(model)
    arm = Arm(model, data, handles)
    q = arm.ik(np.array([0.35, 0.0, 0.95]), np.asarray(Q_WORLD_ROBOT_HAND))
    arm.set_q(q)
    mujoco.mj_forward(model, data)
    return model, data, arm, cam, markers


def test_mujoco_camera_sits_where_the_calibration_says(optics_rig):
    model, data, arm, cam, _ = optics_rig
    p_tcp, q_tcp = arm.tcp_pose()
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "robot/eye")
    np.testing.assert_allclose(data.cam_xpos[i], p_tcp + rotate(q_tcp, cam.p_tcp_cam), atol=1e-9)
    R_cv = matrix_from_quat(quat_mul(q_tcp, cam.q_tcp_cam))
    R_mj = data.cam_xmat[i].reshape(3, 3)  # MuJoCo: x right, y up, looking along -z
    np.testing.assert_allclose(R_mj, R_cv @ np.diag([1.0, -1.0, -1.0]), atol=1e-7)


def test_projection_matches_the_pinhole_model_within_a_third_of_a_pixel(gl, optics_rig):
    model, data, arm, cam, markers = optics_rig
    p_tcp, q_tcp = arm.tcp_pose()
    with CameraRenderer(model, "robot/eye") as r:
        r.request(0, data.qpos)
        rgb, _ = r.result(0)
    assert rgb.shape == (240, 320, 3)
    vv, uu = np.mgrid[0:240, 0:320]
    for name, (pos, colour) in markers.items():
        want = 255 * np.asarray(colour)
        mask = np.all(np.abs(rgb.astype(int) - want) < 40, axis=-1)
        assert mask.sum() > 20, name
        got = np.array([uu[mask].mean(), vv[mask].mean()])
        expected = cam.intrinsics.project(cam.to_camera(np.asarray(pos), p_tcp, q_tcp))
        # 1 px is what the design asks; a third pins the half-pixel convention too.
        assert np.linalg.norm(got - expected) < 0.33, (name, got, expected)


def test_depth_is_metres_along_the_optical_axis_within_a_millimetre(gl, optics_rig):
    model, data, arm, cam, _ = optics_rig
    p_tcp, q_tcp = arm.tcp_pose()
    p_cam = p_tcp + rotate(q_tcp, cam.p_tcp_cam)
    R_wc = matrix_from_quat(quat_mul(q_tcp, cam.q_tcp_cam))
    k = cam.intrinsics
    vv, uu = np.mgrid[0:240, 0:320]
    rays = np.stack(((uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu, float)), -1)
    # The wall's front face is the plane x = 1.0: z = (1 - p_x) / (R_wc r)_x.
    z_plane = (1.0 - p_cam[0]) / (rays @ R_wc.T)[..., 0]
    with (
        CameraRenderer(model, "robot/eye") as raw,
        CameraRenderer(model, "robot/eye", sensor=NOISELESS) as sensed,
    ):
        raw.request(0, data.qpos)
        sensed.request(0, data.qpos, noise_seed=5)
        rgb, depth = raw.result(0)
        _, depth_sensed = sensed.result(0)
    wall = np.all(np.abs(rgb.astype(int) - 128) <= 1, axis=-1)  # the grey wall, not the markers
    wall &= np.abs(depth - z_plane) < 0.05
    assert wall.sum() > 0.2 * wall.size
    assert np.abs(depth[wall] - z_plane[wall]).max() < 1e-3
    np.testing.assert_array_equal(depth_sensed[wall], depth[wall])
    background = np.all(rgb == 0, axis=-1)
    assert background.sum() > 1000
    assert depth[background].min() > 10.0  # the far plane in a perfect render...
    assert not depth_sensed[background].any()  # ... and no depth from the sensor


# ------------------------------------------------------------------ the textured face


def _square_camera(world: mujoco.MjsBody, name: str, sign: float) -> None:
    """A D435i-like camera 0.35 m out on the object's ``sign * x`` axis, facing it squarely."""
    x_right = np.array([0.0, sign, 0.0])
    y_down = np.array([0.0, 0.0, -1.0])
    z_fwd = np.array([-sign, 0.0, 0.0])
    R = np.column_stack((x_right, y_down, z_fwd))
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    add_pinhole_camera(world, name, (sign * 0.35, 0.0, 0.0), q, CameraIntrinsics.d435i_320x240())


@pytest.fixture(scope="module")
def box_rig():
    obj = OBJECTS["box-large"]
    spec = mujoco.MjSpec()
    spec.visual.headlight.ambient = [0.6, 0.6, 0.6]
    spec.visual.headlight.diffuse = [0.4, 0.4, 0.4]
    handles = add_object(spec, obj, name="object")
    _square_camera(spec.worldbody, "minus_x", -1.0)
    _square_camera(spec.worldbody, "plus_x", 1.0)
    model = spec.compile()
    return obj, handles, model


def _zncc(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    return float((a * b).sum() / math.sqrt((a * a).sum() * (b * b).sum()))


@pytest.mark.parametrize("side", ["minus_x", "plus_x"])
def test_texture_lies_on_the_face_as_the_tracker_expects(gl, box_rig, side):
    cv2 = pytest.importorskip("cv2")
    obj, _, model = box_rig
    face = textured_face(obj)
    assert face is not None
    if side == "plus_x":
        face = face.turned()
    with CameraRenderer(model, side) as r:
        r.request(0, np.asarray(model.qpos0))
        rgb, _ = r.result(0)
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, side)
    R_mj = model.cam_mat0[cam_id].reshape(3, 3)
    R_wc = R_mj @ np.diag([1.0, -1.0, -1.0])  # back to OpenCV axes
    p_wc = model.cam_pos0[cam_id]
    # The object frame is the world frame here (qpos0): x_cam = R_wc^T (x_obj - p_wc).
    H = face.homography_to_camera(
        CameraIntrinsics.d435i_320x240().K, R_wc.T, -R_wc.T @ p_wc + R_wc.T @ (
            FACE_OFFSET_M * face.normal
        ),
    )  # fmt: skip
    tex = face.texture()
    h, w = tex.shape[:2]
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    img_corners = (H @ np.c_[corners, np.ones(4)].T).T
    img_corners = img_corners[:, :2] / img_corners[:, 2:]
    # The rendered plate's silhouette is where its corners are predicted.
    lit = rgb.max(axis=-1) > 0
    rows, cols = np.nonzero(lit)
    assert abs(cols.min() - 0.5 - img_corners[:, 0].min()) <= 1.0
    assert abs(cols.max() + 0.5 - img_corners[:, 0].max()) <= 1.0
    assert abs(rows.min() - 0.5 - img_corners[:, 1].min()) <= 1.0
    assert abs(rows.max() + 0.5 - img_corners[:, 1].max()) <= 1.0
    mask = cv2.warpPerspective(np.ones((h, w), np.uint8), H, (320, 240), flags=cv2.INTER_NEAREST)
    mask = cv2.erode(mask, np.ones((5, 5), np.uint8)) > 0
    assert mask.sum() > 5000
    grey = rgb.astype(float).mean(axis=-1)[mask]

    def warped(texture: np.ndarray) -> np.ndarray:
        out = cv2.warpPerspective(texture, H, (320, 240), flags=cv2.INTER_LINEAR)
        return out.astype(float).mean(axis=-1)[mask]

    assert _zncc(grey, warped(tex)) > 0.8
    # The test can fail: a mirrored or upside-down texture does not match.
    assert _zncc(grey, warped(np.ascontiguousarray(tex[:, ::-1]))) < 0.5
    assert _zncc(grey, warped(np.ascontiguousarray(tex[::-1]))) < 0.5


def test_plates_leave_mass_inertia_and_contacts_alone():
    obj = OBJECTS["box-large"]
    models = []
    for textured in (False, True):
        spec = mujoco.MjSpec()
        h = add_object(spec, obj, name="object", textured_faces=textured)
        models.append((spec.compile(), h))
    (plain, h0), (textured, h1) = models
    assert h0.face_geoms == () and h1.face_geoms == ("object/face_minus_x", "object/face_plus_x")
    b0, b1 = h0.body_id(plain), h1.body_id(textured)
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass"):
        np.testing.assert_array_equal(getattr(plain, field)[b0], getattr(textured, field)[b1])
    assert textured.body_mass[b1] == obj.mass_kg
    for g in h1.face_geoms:
        gid = mujoco.mj_name2id(textured, mujoco.mjtObj.mjOBJ_GEOM, g)
        assert textured.geom_contype[gid] == 0 and textured.geom_conaffinity[gid] == 0
        mat = textured.geom_matid[gid]
        assert textured.mat_specular[mat] == 0.0 and textured.mat_reflectance[mat] == 0.0
    spec = mujoco.MjSpec()
    assert add_object(spec, OBJECTS["bottle"], name="object").face_geoms == ()


def test_plates_change_no_physics(monkeypatch):
    def run_once(textured: bool):
        if not textured:
            plain = sim_scene.build_scene

            def build(scene, **kw):
                return plain(scene, textured_faces=False)

            monkeypatch.setattr(sim_scene, "build_scene", build)
        overrides = {"object": "box-large", "controller": "threshold", "timeout_s": 1.6}
        world = build_world(build_config(RunOptions(scenario="h2r", overrides=overrides)))
        monkeypatch.undo()
        n_geoms = world.scene.model.ngeom
        return world.run().trial, n_geoms

    (with_plates, n1), (without, n0) = run_once(True), run_once(False)
    assert n1 == n0 + 2
    for topic in ("/truth/object/pose", "/truth/receiver/wrench", "/receiver/ft/wrench"):
        np.testing.assert_array_equal(with_plates.values(topic), without.values(topic))


# ------------------------------------------------------------------ the loop


class _Watcher:
    """Wraps a robot controller and keeps what its camera showed at each tick."""

    def __init__(self, party) -> None:
        self.party = party
        self.role: Role = party.role
        self.name = getattr(party, "name", type(party).__name__)
        self.seen: list[tuple[float, CameraFrame | None, np.ndarray, np.ndarray]] = []

    def reset(self, obs: Observation) -> None:
        self.party.reset(obs)

    def step(self, obs: Observation) -> Command:
        self.seen.append((obs.t_s, obs.camera, obs.p_world_ee, obs.q_world_ee))
        return self.party.step(obs)


def _vision_trial(vision: bool):
    overrides = {
        "object": "box-large",
        "controller": "threshold",  # it ignores the camera: the physics must not change
        "vision": vision,
        "timeout_s": 0.9,
        "seed": 4,
    }
    watchers: list[_Watcher] = []

    def wrap(party):
        watchers.append(_Watcher(party))
        return watchers[-1]

    world = build_world(build_config(RunOptions(scenario="h2r", overrides=overrides)), wrap)
    result = world.run()
    return result, watchers[0]


@pytest.fixture(scope="module")
def vision_runs(gl):
    started: list[CameraRenderer] = []
    real = sim_world.CameraRenderer

    def spy(*args, **kwargs):
        started.append(real(*args, **kwargs))
        return started[-1]

    mp = pytest.MonkeyPatch()
    mp.setattr(sim_world, "CameraRenderer", spy)
    try:
        a = _vision_trial(True)
        b = _vision_trial(True)
    finally:
        mp.undo()
    return a, b, started


def test_frames_arrive_one_period_after_capture(vision_runs):
    (result, watcher), _, _ = vision_runs
    frames = [f for _, f, _, _ in watcher.seen if f is not None]
    assert frames, "no frame arrived"
    stamps = sorted({f.stamp_s for f in frames})
    # Captured on the first tick at or after k / 60 s.
    np.testing.assert_allclose(
        stamps, [math.ceil(k * PERIOD_S * 1000 - 1e-6) / 1000 for k in range(len(stamps))]
    )
    last = None
    for t, frame, _, _ in watcher.seen:
        if t < PERIOD_S - 1e-9:
            assert frame is None  # nothing before the first stamp + 1/60 s
            continue
        assert frame is not None
        arrived = [s for s in stamps if s + PERIOD_S <= t + 1e-9]
        assert frame.stamp_s == pytest.approx(arrived[-1])  # the newest that has arrived
        if last is not None:
            assert (frame is last) == (frame.stamp_s == last.stamp_s)
        last = frame
    # The recorder keeps each frame's stamp at the tick it arrived.
    series = result.trial.series("/receiver/camera/stamp")
    delay = series.t - np.asarray(series.values)[:, 0]
    assert np.all(delay >= PERIOD_S - 1e-9) and np.all(delay < PERIOD_S + 1e-3)
    assert result.trial.meta["cameras"]["receiver"]["frames"] >= len(stamps)


def test_frame_pose_is_the_robots_own_kinematics_at_capture(vision_runs):
    (_, watcher), _, _ = vision_runs
    tcp_at = {round(t, 6): (p, q) for t, _, p, q in watcher.seen}
    cam = DEFAULT_EYE_IN_HAND
    checked = 0
    for _, frame, _, _ in watcher.seen:
        if frame is None or round(frame.stamp_s, 6) not in tcp_at:
            continue
        p, q = tcp_at[round(frame.stamp_s, 6)]
        np.testing.assert_allclose(frame.p_world_cam, p + rotate(q, cam.p_tcp_cam), atol=1e-12)
        np.testing.assert_allclose(frame.q_world_cam, quat_mul(q, cam.q_tcp_cam), atol=1e-12)
        assert frame.rgb.shape == (240, 320, 3) and frame.depth_m.shape == (240, 320)
        assert not frame.rgb.flags.writeable
        checked += 1
    assert checked > 10


def test_same_seed_same_frames_and_no_process_left(vision_runs):
    (_, wa), (_, wb), started = vision_runs
    fa = {f.stamp_s: f for _, f, _, _ in wa.seen if f is not None}
    fb = {f.stamp_s: f for _, f, _, _ in wb.seen if f is not None}
    assert fa.keys() == fb.keys()
    for s, f in fa.items():
        assert np.array_equal(f.rgb, fb[s].rgb) and np.array_equal(f.depth_m, fb[s].depth_m)
    # Noisy, but the noise is the seed's: consecutive frames of a still scene differ.
    first, second = fa[min(fa)], fa[sorted(fa)[1]]
    assert not np.array_equal(first.rgb, second.rgb)
    assert len(started) == 2
    for r in started:
        assert r._proc.exitcode is not None and not r._proc.is_alive()
    assert multiprocessing.active_children() == []


def test_without_a_camera_no_process_and_the_same_trial(vision_runs, monkeypatch):
    (with_camera, _), _, _ = vision_runs

    def refuse(*args, **kwargs):
        raise AssertionError("a renderer was started without a camera")

    monkeypatch.setattr(sim_world, "CameraRenderer", refuse)
    without, watcher = _vision_trial(False)
    assert all(f is None for _, f, _, _ in watcher.seen)
    a, b = with_camera.trial, without.trial
    extra = {"/receiver/camera/stamp"}
    assert set(a.topics) - set(b.topics) == extra
    for topic in b.topics:
        if topic.endswith("step_us"):
            continue
        va, vb = a.series(topic).values, b.series(topic).values
        if isinstance(vb, list):
            assert va == vb, topic
        else:
            np.testing.assert_array_equal(va, vb, err_msg=topic)
    assert "cameras" not in without.trial.meta


# ------------------------------------------------------------------ failures


def test_no_gl_context_is_a_clear_not_available_error():
    spec = mujoco.MjSpec()
    add_pinhole_camera(spec.worldbody, "cam", (0, 0, 0), (1, 0, 0, 0), ODD_INTRINSICS)
    r = CameraRenderer(spec.compile(), "cam", gl_backend="no-such-backend")
    with pytest.raises(NotAvailableError) as info:
        r.request(0, np.zeros(0))
    msg = str(info.value)
    assert "OpenGL context" in msg and "MUJOCO_GL=egl" in msg and "no-such-backend" in msg
    r.close()
    assert r._proc.exitcode is not None


def test_a_vision_trial_without_gl_fails_before_the_first_tick(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")  # only the child reads it now
    world = build_world(build_config(RunOptions(scenario="h2r", overrides={"vision": True})))
    with pytest.raises(NotAvailableError, match="MUJOCO_GL=egl"):
        world.run()
    assert multiprocessing.active_children() == []


def test_renderer_refuses_bad_requests(gl):
    spec = mujoco.MjSpec()
    add_pinhole_camera(spec.worldbody, "cam", (0, 0, 0), (1, 0, 0, 0), ODD_INTRINSICS)
    spec.worldbody.add_camera(name="plain")
    model = spec.compile()
    with pytest.raises(ConfigError, match="no camera 'nope'"):
        CameraRenderer(model, "nope")
    with pytest.raises(ConfigError, match="no pinhole intrinsics"):
        CameraRenderer(model, "plain")
    with CameraRenderer(model, "cam") as r:
        with pytest.raises(InputError, match="qpos"):
            r.request(0, np.zeros(3))
        with pytest.raises(InputError, match="never requested"):
            r.result(7)
        r.request(1, np.zeros(0))
        with pytest.raises(InputError, match="pending"):
            r.request(1, np.zeros(0))
        rgb, depth = r.result(1)
        assert rgb.shape == (240, 320, 3) and depth.dtype == np.float32
    with pytest.raises(NotAvailableError, match="closed"):
        r.result(1)


def test_add_eye_in_hand_camera_needs_the_tcp_on_the_hand_body():
    spec = mujoco.MjSpec()
    handles = add_panda(spec, prefix="robot/", hand=get_hand("wsg50"))
    wrong = dataclasses.replace(handles, hand_body=handles.body_names[0])
    with pytest.raises(ConfigError, match="directly on the hand body"):
        add_eye_in_hand_camera(spec, wrong, DEFAULT_EYE_IN_HAND, "eye")
    with pytest.raises(ConfigError, match="no TCP site"):
        add_eye_in_hand_camera(
            spec, dataclasses.replace(handles, tcp_site="nope"), DEFAULT_EYE_IN_HAND, "eye"
        )
    assert sim_camera.mujoco_quat_from_opencv((1.0, 0.0, 0.0, 0.0)).tolist() == [0, 1, 0, 0]
