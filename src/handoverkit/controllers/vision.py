"""Visual servoing onto the object in the partner's hand (seed 004 II-B, Fig. 3).

:class:`FaceServo` is the visual part of seed 004's H2R: it tracks the
object's textured planar face in the eye-in-hand camera's colour image
(:class:`~handoverkit.perception.homography.HomographyTracker`, eq. 16),
measures 3-D feature points on it from the depth image, and servoes the
camera so that those points reach where they are when the robot holds the
object (:class:`~handoverkit.control.visual_servo.VisualServoController`,
eq. 4-15, with the EKF on the object's velocity). A controller calls
:meth:`FaceServo.start` once it expects the object in view, then
:meth:`FaceServo.update` on every new camera frame, and drives its TCP with
the world-frame twist it returns.

**What it knows.** The object's model: its textured face
(:func:`~handoverkit.perception.textures.textured_face`, the same texture as
the tracker's template: a label and its scan), the robot's grasp on it (the
TCP pose in the object frame where the hand closes), and the camera's
calibration (:class:`~handoverkit.perception.gestures.EyeInHandCamera`). The
target features ``s*`` are the feature points in the camera frame at that
grasp, computed from the model, as seed 004 takes them from a reference image
shot at the grasp pose. The track starts from a *predicted* object pose (the
partner's tracked hand and the upright object the scene starts with), never
from the simulator's.

**Features.** The template is the part of the face the camera sees at the
grasp pose, trimmed by ``roi_margin`` on each side so that its corners stay
in view while the hand closes in. The four corners of that patch, carried to
the current image by the tracked homography (eq. 16), are the features; their
3-D positions come from the depth image through a plane fitted to the depth
of a 5x5 grid of points on the patch (samples more than 2 cm from their
median depth dropped, then least squares, refitted without the points more
than ``plane_outlier_m`` off it), and not from the depth at the
four pixels alone: a finger over one corner, or a depth hole at the face's
edge, would otherwise move that feature by centimetres. Fewer than
``min_plane_points`` good depth samples, or a lost track, give non-finite
features: the EKF then predicts (eq. 15 on the predicted features), and after
``lost_after_s`` without a measurement :meth:`FaceServo.update` reports the
track lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from handoverkit.control.visual_servo import (
    VisualServoCommand,
    VisualServoController,
    VisualServoParams,
    twist_world_from_camera,
)
from handoverkit.errors import ConfigError
from handoverkit.party import CameraFrame
from handoverkit.perception.gestures import EyeInHandCamera
from handoverkit.perception.homography import HomographyTracker, TrackResult
from handoverkit.perception.textures import TexturedFace
from handoverkit.spatial import check_unit_quat, matrix_from_quat

__all__ = ["FaceServo", "FaceServoParams", "FaceServoStep"]

_GRID = 5  # depth samples per side of the patch for the plane fit
_DEPTH_GATE_M = 0.02  # samples this far from the median depth are not on the face


@dataclass(frozen=True)
class FaceServoParams:
    """Settings of :class:`FaceServo` (the servo's gains: seed 004 Table I).

    Attributes:
        servo: the visual servo's gain, accuracy and EKF covariances.
        use_ekf: compensate the object's estimated velocity (eq. 14); ``False``
            is the baseline of seed 004 Fig. 6 without the EKF.
        roi_margin: fraction of the face visible at the grasp pose trimmed off
            each side of the template, in ``[0, 0.45]``.
        plane_outlier_m: depth samples farther than this from the first plane
            fit are dropped before the second, m.
        min_plane_points: the fewest good depth samples that make a plane.
        lost_after_s: without a measurement for this long the track is lost, s.
        max_speed_mps: the commanded TCP speed is clipped to this, m/s (a
            safety bound; seed 004 gives none).
        max_rate_radps: the commanded angular rate is clipped to this, rad/s.
        tracker_levels: pyramid levels of the homography tracker.
        min_correlation: the tracker's lowest accepted ZNCC.
        standoff_m: servo to this far behind the grasp along the approach
            axis (the TCP's ``+z``), m; 0: onto the grasp itself. A tracking
            experiment (seed 004 Fig. 6) keeps the fingers off the object so
            the person never feels the robot and keeps moving it.
        search_px: :meth:`FaceServo.start` looks for the face this far (px)
            around where the prediction puts it
            (:meth:`~handoverkit.perception.homography.HomographyTracker.acquire`):
            a tracked hand 1-2 cm off moves it 10-20 px at 0.25 m.
    """

    servo: VisualServoParams = field(default_factory=VisualServoParams)
    use_ekf: bool = True
    roi_margin: float = 0.15
    plane_outlier_m: float = 0.005
    min_plane_points: int = 6
    lost_after_s: float = 0.3
    max_speed_mps: float = 0.3
    max_rate_radps: float = 1.0
    tracker_levels: int = 3
    min_correlation: float = 0.75
    search_px: int = 40
    standoff_m: float = 0.0

    def __post_init__(self) -> None:
        owner = "FaceServoParams"
        if not isinstance(self.servo, VisualServoParams):
            raise ConfigError(f"{owner}.servo: expected a VisualServoParams, got {self.servo!r}")
        if not isinstance(self.use_ekf, bool):
            raise ConfigError(f"{owner}.use_ekf: expected True or False, got {self.use_ekf!r}")
        for name, low, high in (
            ("roi_margin", 0.0, 0.45),
            ("plane_outlier_m", 1e-6, math.inf),
            ("lost_after_s", 0.0, math.inf),
            ("max_speed_mps", 1e-6, math.inf),
            ("max_rate_radps", 1e-6, math.inf),
            ("min_correlation", 0.0, 0.999),
            ("standoff_m", 0.0, 0.5),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and low <= v <= high
            ):
                raise ConfigError(
                    f"{owner}.{name}: expected a number in [{low}, {high}], got {v!r}"
                )
        for name, low in (("min_plane_points", 3), ("tracker_levels", 1), ("search_px", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int) and v >= low):
                raise ConfigError(f"{owner}.{name}: expected an integer >= {low}, got {v!r}")


@dataclass(frozen=True, slots=True)
class FaceServoStep:
    """One frame's result of :meth:`FaceServo.update`.

    Attributes:
        twist_world: the TCP's commanded world twist ``[v; omega]``, ``(6,)``,
            m/s and rad/s (clipped to the speed bounds); zero when lost.
        command: the servo's command and its parts (camera frame), or ``None``
            when there was nothing to servo on (lost).
        track: this frame's tracker result.
        measured: whether this frame gave finite features.
        lost: no measurement for ``lost_after_s``: the servo stopped.
    """

    twist_world: np.ndarray
    command: VisualServoCommand | None
    track: TrackResult | None
    measured: bool
    lost: bool


class FaceServo:
    """Track the object's textured face and servo the camera to the grasp (module docstring).

    Args:
        camera: the eye-in-hand camera's calibration.
        face: the object's textured face (object frame).
        p_obj_tcp: the TCP position at the grasp, object frame, ``(3,)``, m.
        q_obj_tcp: the TCP orientation at the grasp, object frame, ``(4,)``.
        params: settings (defaults: seed 004 Table I for the servo).

    Attributes:
        s_target: ``(4, 3)`` target features, camera frame at the grasp, m.
        ref_uv: ``(4, 2)`` the features' texture pixels (the patch corners).
        tracker: the homography tracker (template: the face's texture).
        servo: the visual servo (``None`` until :meth:`start`).
        started: whether a track is running.

    Raises:
        ConfigError: a grasp from which the camera does not see the face (too
            little of it in view for a template), or bad parameters.
    """

    def __init__(
        self,
        camera: EyeInHandCamera,
        face: TexturedFace,
        p_obj_tcp: np.ndarray,
        q_obj_tcp: np.ndarray,
        params: FaceServoParams | None = None,
    ) -> None:
        self.params = params or FaceServoParams()
        if not isinstance(camera, EyeInHandCamera):
            raise ConfigError(f"FaceServo.camera: expected an EyeInHandCamera, got {camera!r}")
        if not isinstance(face, TexturedFace):
            raise ConfigError(f"FaceServo.face: expected a TexturedFace, got {face!r}")
        self.camera = camera
        self.face = face
        self._K = camera.intrinsics.K
        R_tcp_cam = matrix_from_quat(camera.q_tcp_cam)
        self._p_cam_tcp = -(R_tcp_cam.T @ camera.p_tcp_cam)  # the TCP in camera coordinates
        R_obj_tcp = matrix_from_quat(check_unit_quat(q_obj_tcp, "FaceServo.q_obj_tcp"))
        p_obj_tcp = np.asarray(p_obj_tcp, dtype=float) - R_obj_tcp[:, 2] * self.params.standoff_m
        R_obj_cam = R_obj_tcp @ R_tcp_cam
        p_obj_cam = p_obj_tcp + R_obj_tcp @ camera.p_tcp_cam
        R_cam_obj = R_obj_cam.T
        p_cam_obj = -(R_cam_obj @ p_obj_cam)
        c_cam = R_cam_obj @ face.centre + p_cam_obj
        if not (c_cam[2] > 0 and float((R_cam_obj @ face.normal) @ c_cam) < 0):
            raise ConfigError(
                "FaceServo: the object's face is behind the camera or turned away from it at "
                "the grasp pose: check the camera's mount and the grasp"
            )
        texture = face.texture()
        roi = self._visible_roi(face.homography_to_camera(self._K, R_cam_obj, p_cam_obj))
        self.tracker = HomographyTracker(
            texture,
            roi=roi,
            levels=self.params.tracker_levels,
            min_correlation=self.params.min_correlation,
            image_size=(camera.intrinsics.width, camera.intrinsics.height),
        )
        self.ref_uv = self.tracker.corners_ref_uv.copy()
        x0, y0, rw, rh = roi
        g = np.linspace(0.1, 0.9, _GRID)
        self._grid_uv = np.array([[x0 + a * (rw - 1), y0 + b * (rh - 1)] for b in g for a in g])
        self.s_target = (R_cam_obj @ face.point_of_pixel(self.ref_uv).T).T + p_cam_obj
        self.servo: VisualServoController | None = None
        self.started = False
        self._t_frame: float | None = None
        self._t_measured: float | None = None

    def _visible_roi(self, H_goal: np.ndarray) -> tuple[int, int, int, int]:
        """The texture patch seen at the grasp pose, trimmed by ``roi_margin`` (texture px)."""
        k = self.camera.intrinsics
        w_px, h_px = self.face.size_px
        # The image border back in texture pixels: the face is seen square-on at the
        # grasp, so the visible part is (nearly) an axis-aligned rectangle.
        border = np.array(
            [[0.0, 0.0], [k.width - 1, 0.0], [k.width - 1, k.height - 1], [0.0, k.height - 1]]
        )
        Hi = np.linalg.inv(H_goal)
        pts = np.column_stack((border, np.ones(4))) @ Hi.T
        uv = pts[:, :2] / pts[:, 2:3]
        x_lo = max(0.0, float(np.sort(uv[:, 0])[1]))
        x_hi = min(w_px - 1.0, float(np.sort(uv[:, 0])[2]))
        y_lo = max(0.0, float(np.sort(uv[:, 1])[1]))
        y_hi = min(h_px - 1.0, float(np.sort(uv[:, 1])[2]))
        m = self.params.roi_margin
        dx, dy = m * (x_hi - x_lo), m * (y_hi - y_lo)
        x0, x1 = math.ceil(x_lo + dx), math.floor(x_hi - dx)
        y0, y1 = math.ceil(y_lo + dy), math.floor(y_hi - dy)
        if x1 - x0 < 32 or y1 - y0 < 32:
            raise ConfigError(
                f"FaceServo: the camera sees too little of the object's face at the grasp pose "
                f"(a {max(x1 - x0, 0)}x{max(y1 - y0, 0)} px patch of its texture; at least 32x32 "
                f"needed): check the camera's mount and the grasp"
            )
        return (x0, y0, x1 - x0 + 1, y1 - y0 + 1)

    # -- the track ----------------------------------------------------------

    def predicted_homography(
        self, frame: CameraFrame, p_world_obj: np.ndarray, q_world_obj: np.ndarray
    ) -> np.ndarray | None:
        """The template-to-image homography of an object pose; None if its patch is out of view."""
        R_world_cam = matrix_from_quat(frame.q_world_cam)
        R_cam_obj = R_world_cam.T @ matrix_from_quat(q_world_obj)
        p_cam_obj = R_world_cam.T @ (np.asarray(p_world_obj, dtype=float) - frame.p_world_cam)
        pts_cam = (R_cam_obj @ self.face.point_of_pixel(self.ref_uv).T).T + p_cam_obj
        if np.any(pts_cam[:, 2] <= 0.02):
            return None
        k = self.camera.intrinsics
        uv = k.project(pts_cam)
        if not (
            np.all(uv[:, 0] >= 0)
            and np.all(uv[:, 0] <= k.width - 1)
            and np.all(uv[:, 1] >= 0)
            and np.all(uv[:, 1] <= k.height - 1)
        ):
            return None
        return self.face.homography_to_camera(self._K, R_cam_obj, p_cam_obj)

    def start(self, frame: CameraFrame, p_world_obj: np.ndarray, q_world_obj: np.ndarray) -> bool:
        """Start tracking from a predicted object pose.

        Returns False (and does not start) when the patch would not be in view
        there, or when the tracker does not find it in ``frame`` near there.
        """
        H0 = self.predicted_homography(frame, p_world_obj, q_world_obj)
        if H0 is None:
            return False
        if not self.tracker.acquire(frame.rgb, H0, search_px=self.params.search_px):
            return False
        self.servo = VisualServoController(
            self.s_target, self.params.servo, use_ekf=self.params.use_ekf
        )
        self.started = True
        self._t_frame = None
        self._t_measured = None
        return True

    def stop(self) -> None:
        """End the track (the next :meth:`start` begins afresh)."""
        self.started = False
        self.servo = None

    def features(self, frame: CameraFrame, track: TrackResult) -> np.ndarray:
        """The four 3-D features ``(4, 3)`` (camera frame, m) of a good track; NaN if no plane."""
        H = track.H
        k = self.camera.intrinsics
        grid = _apply(H, self._grid_uv)
        corners = _apply(H, self.ref_uv)
        plane = _fit_plane(
            grid, frame.depth_m, k.K, self.params.plane_outlier_m, self.params.min_plane_points
        )
        if plane is None:
            return np.full((4, 3), np.nan)
        n, d = plane  # n . x = d, camera frame
        rays = np.column_stack(
            ((corners[:, 0] - k.cx) / k.fx, (corners[:, 1] - k.cy) / k.fy, np.ones(4))
        )
        denom = rays @ n
        if np.any(np.abs(denom) < 1e-6):
            return np.full((4, 3), np.nan)
        return rays * (d / denom)[:, None]

    def update(self, frame: CameraFrame) -> FaceServoStep:
        """Process a new frame; the TCP twist to hold until the next one.

        Raises:
            RuntimeError: called before :meth:`start`.
        """
        if not self.started or self.servo is None:
            raise RuntimeError("FaceServo.update: call start() first")
        t = float(frame.stamp_s)
        dt = 1.0 / 60.0 if self._t_frame is None else max(t - self._t_frame, 1e-4)
        self._t_frame = t
        track = self.tracker.track(frame.rgb)
        s = self.features(frame, track) if track.ok else np.full((4, 3), np.nan)
        measured = bool(np.all(np.isfinite(s)))
        if measured:
            self._t_measured = t
        lost = self._t_measured is None or t - self._t_measured > self.params.lost_after_s
        if lost or (not measured and self.servo.ekf is None):
            return FaceServoStep(np.zeros(6), None, track, measured, lost=lost)
        cmd = self.servo.step(s, dt)
        tw = twist_world_from_camera(cmd.twist_cam, frame.q_world_cam, self._p_cam_tcp)
        v, w = tw[:3], tw[3:]
        sv, sw = float(np.linalg.norm(v)), float(np.linalg.norm(w))
        p = self.params
        if sv > p.max_speed_mps:
            v = v * (p.max_speed_mps / sv)
        if sw > p.max_rate_radps:
            w = w * (p.max_rate_radps / sw)
        return FaceServoStep(np.concatenate((v, w)), cmd, track, measured, lost=False)


def _apply(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    p = np.column_stack((uv, np.ones(len(uv)))) @ H.T
    return p[:, :2] / p[:, 2:3]


def _fit_plane(
    uv: np.ndarray, depth: np.ndarray, K: np.ndarray, outlier_m: float, min_points: int
) -> tuple[np.ndarray, float] | None:
    """Plane ``n . x = d`` (unit ``n`` toward the camera's -z side) through the depth at ``uv``."""
    h, w = depth.shape
    col = np.floor(uv[:, 0] + 0.5).astype(int)
    row = np.floor(uv[:, 1] + 0.5).astype(int)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    z = np.full(len(uv), np.nan)
    z[inside] = depth[row[inside], col[inside]]
    good = np.isfinite(z) & (z > 0)
    if int(good.sum()) < min_points:
        return None
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    # A coarse gate about the median depth first: an occluding finger is centimetres
    # nearer than the face, and would tilt the first fit toward itself.
    good &= np.abs(z - np.nanmedian(np.where(good, z, np.nan))) < _DEPTH_GATE_M
    if int(good.sum()) < min_points:
        return None
    zg = z[good]
    pts = np.column_stack(((uv[good, 0] - cx) / fx * zg, (uv[good, 1] - cy) / fy * zg, zg))
    for _ in range(2):
        c = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - c)
        n = vt[2]
        if n[2] > 0:
            n = -n
        d = float(n @ c)
        resid = np.abs(pts @ n - d)
        keep = resid <= outlier_m
        if keep.all():
            break
        if int(keep.sum()) < min_points:
            return None
        pts = pts[keep]
    return n, d
