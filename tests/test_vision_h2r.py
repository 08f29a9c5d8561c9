"""Seed 004's visual H2R in the simulator: rendered tracking and the closed loop.

``test_tracking_a_rendered_moving_box...`` tracks the face of a box moved in
front of the eye-in-hand camera through real renders (MuJoCo offscreen, the
camera's noise) and checks the tracked corners against where the true pose
projects them (ground truth is fine in a test; the controller never sees it).
``test_h2r_with_vision...`` runs the whole H2R of the paper against a person
who keeps moving the box: gesture cue, visual servoing with the EKF, grasp,
move back, hold.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from handoverkit.objects import OBJECTS
from handoverkit.runner import RunOptions, build_config, build_world
from handoverkit.scenario import DEFAULT_EYE_IN_HAND
from handoverkit.spatial import matrix_from_quat, quat_from_axis_angle, quat_mul, rotate

pytest.importorskip("cv2")

BOX = OBJECTS["box-large"]


def test_tracking_a_rendered_moving_box_keeps_its_corners_within_a_pixel(gl):
    from handoverkit.controllers.vision import FaceServo
    from handoverkit.perception.textures import textured_face
    from handoverkit.sim.camera import CameraRenderer

    world = build_world(
        build_config(RunOptions(scenario="h2r", overrides={"object": "box-large", "vision": True}))
    )
    sc = world.scene
    m, d = sc.model, sc.data
    body = sc.bodies["robot"]
    mujoco.mj_forward(m, d)
    p_tcp, q_tcp = body.arm.tcp_pose()
    cam = DEFAULT_EYE_IN_HAND
    p_cam = p_tcp + rotate(q_tcp, cam.p_tcp_cam)
    q_cam = quat_mul(q_tcp, cam.q_tcp_cam)
    R_wc = matrix_from_quat(q_cam)
    face = textured_face(BOX)
    # The robot's grasp (as haptic-fsm aims it): here it only chooses the template.
    servo = FaceServo(cam, face, np.asarray(BOX.grasp_offset_receiver), q_tcp)
    joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, sc.object_handles.joint)
    qadr = int(m.jnt_qposadr[joint])
    # The box 24 cm in front of the camera along its axis, then moved and turned frame by frame.
    p0 = p_cam + R_wc @ np.array([0.0, 0.0, 0.24]) - face.centre
    n = 40
    errors = []
    with CameraRenderer(m, body.camera_name) as renderer:
        renderer.wait_ready()
        for k in range(n):
            s = k / (n - 1)
            p_obj = p0 + np.array([0.0, 0.03 * math.sin(2 * s), 0.02 * s])  # up to 3 cm
            q_obj = quat_from_axis_angle(np.array([0.0, 0.0, math.radians(10.0) * s]))
            qpos = d.qpos.copy()
            qpos[qadr : qadr + 3] = p_obj
            qpos[qadr + 3 : qadr + 7] = q_obj
            renderer.request(k, qpos, noise_seed=k)
            rgb, _ = renderer.result(k)
            R_cam_obj = R_wc.T @ matrix_from_quat(q_obj)
            p_cam_obj = R_wc.T @ (p_obj - p_cam)
            pts = (R_cam_obj @ face.point_of_pixel(servo.ref_uv).T).T + p_cam_obj
            truth = cam.intrinsics.project(pts)
            if k == 0:
                H0 = face.homography_to_camera(cam.intrinsics.K, R_cam_obj, p_cam_obj)
                servo.tracker.reset(H0)
            res = servo.tracker.track(rgb)
            assert res.ok, res.reason
            errors.append(float(np.max(np.linalg.norm(res.corners_uv - truth, axis=1))))
    assert max(errors) < 1.0, errors  # px, every corner of every frame


def test_h2r_with_vision_servoes_onto_a_moving_box_and_takes_it(gl, tmp_path, capsys):
    """The issue's command: the person's sign, the servo with the EKF, grasp, move back, hold."""
    from handoverkit.cli import VISION_OBJECT, VISION_TIMEOUT_S, main
    from handoverkit.recording import read_trial

    argv = ["run", "h2r", "--controller", "haptic-fsm", "--vision", "--human-profile", "mover"]
    assert main([*argv, "--seed", "0", "--json", "--out", str(tmp_path)]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert (VISION_OBJECT, VISION_TIMEOUT_S) == ("box-large", 20.0)
    assert metrics["success"], metrics.get("failure")
    trial = read_trial(tmp_path / "trial.mcap")
    assert trial.meta["object"] == "box-large" and trial.meta["timeout_s"] == 20.0
    phases = trial.series("/receiver/phase").values
    seq = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert seq[:4] == ["cue_wait", "approach", "grasp", "move_back"], seq
    e = trial.series("/receiver/signal/vs_error_m")
    err = np.asarray(e.values, dtype=float)[:, 0]
    t = np.asarray(e.t)
    servoing = np.isfinite(err)
    assert servoing.sum() > 1000  # ticks under visual servoing
    t_grasp = trial.series("/receiver/phase").t[seq.index("grasp")]
    before = err[servoing & (t <= t_grasp)]  # the tick that closes is the converged one
    assert before[-1] < 0.0075  # seed 004 Table I's eps_vs: converged, then closed
    assert before[0] > 5 * before[-1]
    # The EKF estimated the person's motion: the disturbance part is not zero.
    v_d = np.asarray(trial.series("/receiver/signal/vs_v_d_mps").values, dtype=float)[:, 0]
    assert np.nanmax(v_d) > 0.01
    # Frames arrived at 60 Hz, each one period after capture.
    stamps = trial.series("/receiver/camera/stamp")
    lag = np.asarray(stamps.t) - np.asarray(stamps.values, dtype=float)[:, 0]
    np.testing.assert_allclose(lag, 1.0 / 60.0, atol=1.5e-3)
    assert (tmp_path / "visual_servo.png").stat().st_size > 10_000


_RENDER_SCRIPT = """
import sys
import numpy as np
from handoverkit.runner import RunOptions, build_config, build_world
from handoverkit.sim.render import render_video

out = sys.argv[1]
world = build_world(
    build_config(RunOptions(scenario="h2r", overrides={"object": "box-large", "vision": True}))
)
sc = world.scene
frames = [(0.0, sc.data.qpos.copy())] * 3
for name, inset in (("plain", None), ("inset", "robot/eye_in_hand"), ("bad", "nope")):
    path, note = render_video(sc, frames, f"{out}/{name}.mp4", inset_camera=inset)
    print(name, path is not None, note)
"""


def test_the_video_shows_the_eye_in_hand_view_in_its_corner(gl, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    import os
    import subprocess
    import sys

    # Its own process: MuJoCo picks its GL backend when it is first imported, and
    # this test process may have picked one without a display.
    env = {**os.environ, "MUJOCO_GL": "egl"}
    done = subprocess.run(
        [sys.executable, "-c", _RENDER_SCRIPT, str(tmp_path)],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = dict(line.split(" ", 1) for line in done.stdout.strip().splitlines())
    assert lines["plain"].startswith("True") and lines["inset"].startswith("True"), lines
    assert lines["bad"].startswith("False") and "nope" in lines["bad"]
    images = {}
    for name in ("plain", "inset"):
        reader = imageio_ffmpeg.read_frames(str(tmp_path / f"{name}.mp4"))
        w, h = next(reader)["size"]
        images[name] = np.frombuffer(next(reader), np.uint8).reshape(h, w, 3).astype(float)
    diff = np.abs(images["inset"] - images["plain"]).mean(axis=2)
    k = DEFAULT_EYE_IN_HAND.intrinsics
    corner = diff[8 : 8 + k.height, -k.width - 8 : -8]
    assert corner.mean() > 20  # the camera's view replaced the scene there
    assert diff[h // 2 :, : w // 2].mean() < 2  # and nowhere else
