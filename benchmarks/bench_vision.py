"""Per-frame costs of seed 004's visual pipeline: homography tracking and the VS EKF.

    python benchmarks/bench_vision.py [--frames 50] [--rounds 5]

* ``track``: :class:`handoverkit.perception.homography.HomographyTracker` on a
  320x240 sequence of a seeded textured face that translates 1.5 / 0.8 px and
  turns 0.5 deg per frame over a textured background (the issue's target:
  under 16 ms a frame, one camera period at 60 Hz);
* ``ekf``: one :meth:`handoverkit.control.visual_servo.VisualServoEKF.update`
  for N = 4 points (target: under 200 us), and one
  :meth:`~handoverkit.control.visual_servo.VisualServoController.step`;
* ``face servo``: one :meth:`handoverkit.controllers.vision.FaceServo.update`,
  what haptic-fsm does with each camera frame in a ``--vision`` run (track the
  box's face from its texture, fit the depth plane, the servo step), on exact
  synthetic frames of ``box-large`` 16 cm from the camera moving 1 mm a frame.

Prints the median and the range of the rounds' medians (wall clock,
``perf_counter``); OpenCV's own threads are left as they are. Needs
``pip install "handoverkit[vision]"``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from handoverkit.control.visual_servo import VisualServoController, VisualServoEKF
from handoverkit.perception.homography import HomographyTracker

W, H, X0, Y0, OW, OH = 320, 240, 100, 70, 120, 100


def frames(n: int) -> list[np.ndarray]:
    import cv2

    rng = np.random.default_rng(0)
    noise = rng.uniform(0, 1, (H // 4, W // 4)).astype(np.float32)
    bg = cv2.resize(noise, (W, H), interpolation=cv2.INTER_CUBIC) * 80 + 80
    face = cv2.GaussianBlur(rng.uniform(0, 255, (OH, OW)).astype(np.float32), (0, 0), 1.5)
    c = (X0 + (OW - 1) / 2, Y0 + (OH - 1) / 2)

    def shift(x: float, y: float) -> np.ndarray:
        return np.array([[1.0, 0.0, x], [0.0, 1.0, y], [0.0, 0.0, 1.0]])

    out = []
    for k in range(n):
        a = np.deg2rad(0.5 * k)
        R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])
        M = shift(c[0] + 1.5 * k, c[1] + 0.8 * k) @ R @ shift(-c[0], -c[1]) @ shift(X0, Y0)
        warped = cv2.warpPerspective(face, M, (W, H))
        cover = cv2.warpPerspective(np.ones_like(face), M, (W, H))
        out.append((cover * warped + (1 - cover) * bg).clip(0, 255).astype(np.uint8))
    return out


def time_track(seq: list[np.ndarray]) -> tuple[float, int]:
    tracker = HomographyTracker(seq[0], roi=(X0, Y0, OW, OH))
    times, ok = [], 0
    for f in seq:
        t0 = time.perf_counter()
        ok += tracker.track(f).ok
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, ok


def time_ekf(n: int = 400) -> tuple[float, float]:
    rng = np.random.default_rng(1)
    s = rng.uniform(-0.05, 0.05, (4, 3)) + np.array([0.0, 0.0, 0.4])
    ekf = VisualServoEKF(s.ravel())
    ctrl = VisualServoController(s.ravel() + 0.01)
    v_c = np.zeros(6)
    t_ekf, t_ctrl = [], []
    for _ in range(n):
        y = s.ravel() + rng.normal(0, 1e-4, 12)
        t0 = time.perf_counter()
        ekf.update(y, v_c, 1.0 / 60.0)
        t1 = time.perf_counter()
        ctrl.step(y, 1.0 / 60.0)
        t2 = time.perf_counter()
        t_ekf.append(t1 - t0)
        t_ctrl.append(t2 - t1)
    return statistics.median(t_ekf) * 1e6, statistics.median(t_ctrl) * 1e6


def time_face_servo(n: int = 120) -> float:
    """Median FaceServo.update, ms, on synthetic frames of a box moving 1 mm a frame."""
    import cv2

    from handoverkit.controllers.vision import FaceServo
    from handoverkit.objects import OBJECTS
    from handoverkit.party import CameraFrame
    from handoverkit.perception.textures import textured_face
    from handoverkit.scenario import DEFAULT_EYE_IN_HAND as cam
    from handoverkit.spatial import quat_from_matrix

    box = OBJECTS["box-large"]
    face = textured_face(box)
    tex = face.texture()
    q_obj_tcp = quat_from_matrix(np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]))
    servo = FaceServo(cam, face, np.asarray(box.grasp_offset_receiver), q_obj_tcp)
    k = cam.intrinsics
    R_cam_obj = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    times = []
    for i in range(n):
        p = np.array([0.001 * i, 0.0, 0.22]) - R_cam_obj @ face.centre  # camera = world
        H = face.homography_to_camera(k.K, R_cam_obj, p)
        rgb = cv2.warpPerspective(tex, H, (k.width, k.height), borderValue=(90, 90, 90))
        nrm, c = R_cam_obj @ face.normal, R_cam_obj @ face.centre + p
        z = (nrm @ c) / (((u - k.cx) / k.fx) * nrm[0] + ((v - k.cy) / k.fy) * nrm[1] + nrm[2])
        frame = CameraFrame(
            i / 60.0, rgb, z.astype(np.float32), np.zeros(3), np.array([1.0, 0, 0, 0])
        )
        if i == 0:
            assert servo.start(frame, p, quat_from_matrix(R_cam_obj))
        t0 = time.perf_counter()
        servo.update(frame)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    seq = frames(args.frames)
    track, ekf, ctrl, face = [], [], [], []
    for _ in range(args.rounds):
        ms, ok = time_track(seq)
        track.append(ms)
        e, c = time_ekf()
        ekf.append(e)
        ctrl.append(c)
        face.append(time_face_servo())

    def fmt(xs: list[float], unit: str) -> str:
        return f"{statistics.median(xs):.1f} {unit} [{min(xs):.1f}-{max(xs):.1f}]"

    print(f"track() 320x240, median over {args.frames} frames: {fmt(track, 'ms')}, "
          f"tracked {ok}/{args.frames}")  # fmt: skip
    print(f"VisualServoEKF.update, N = 4:          {fmt(ekf, 'us')}")
    print(f"VisualServoController.step, N = 4:     {fmt(ctrl, 'us')}")
    print(f"FaceServo.update, one camera frame:    {fmt(face, 'ms')}")


if __name__ == "__main__":
    main()
