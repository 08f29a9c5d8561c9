"""A robot's eye-in-hand RGB-D camera in MuJoCo, rendered in its own process (seed 004 II-B).

Seed 004's robot carries an Intel RealSense D435i on its gripper and runs it
at 60 Hz. Here that camera is

* a MuJoCo camera on the robot's hand mount body (:func:`add_eye_in_hand_camera`),
  placed by the controller's own hand-eye calibration
  (:class:`~handoverkit.perception.gestures.EyeInHandCamera`) and given its
  pinhole intrinsics exactly (:func:`add_pinhole_camera`), so that a world
  point's pixel in the render is
  ``CameraIntrinsics.project(EyeInHandCamera.to_camera(point, tcp pose))``;
* rendered by MuJoCo's offscreen renderer in a child process
  (:class:`CameraRenderer`), RGB and linear depth from one pass, so that the
  rendering of one frame overlaps the physics ticks until the frame is due
  (:class:`~handoverkit.sim.sensors.CameraStream` says when that is).

Frames: a camera's pose is given in OpenCV axes (``z`` forward along the
optical axis, ``x`` right, ``y`` down); a MuJoCo camera looks along its
``-z`` with ``+y`` up, a half turn about ``x`` from OpenCV's
(:func:`mujoco_quat_from_opencv`). Pixel coordinates are OpenCV's, integers
at pixel centres.

The child process is started with the ``spawn`` method: it imports
handoverkit afresh and builds its own copy of the model from the parent's
(``MjModel`` pickles). A script that runs a trial with a camera therefore
needs the usual ``if __name__ == "__main__":`` guard. The child makes its
OpenGL context with ``MUJOCO_GL`` from the parent's environment, ``egl``
where it is unset (Mesa's software EGL works headless); where it cannot
make one, :class:`CameraRenderer` raises
:class:`~handoverkit.errors.NotAvailableError` saying so. This module imports
``mujoco`` only inside the functions that need it, so the child chooses its
GL backend before ``mujoco`` is first imported there.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import threading
import time
import weakref
from typing import TYPE_CHECKING, Any

import numpy as np

from handoverkit.errors import ConfigError, InputError, NotAvailableError
from handoverkit.sim.sensors import CameraSensorParams, corrupt_camera_frame

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

    import mujoco

    from handoverkit.perception.gestures import EyeInHandCamera
    from handoverkit.perception.homography import CameraIntrinsics
    from handoverkit.sim.arm import ArmHandles

__all__ = [
    "CameraRenderer",
    "add_eye_in_hand_camera",
    "add_pinhole_camera",
    "mujoco_quat_from_opencv",
]

_PIXEL_PITCH_M = 3e-6
"""Nominal pixel pitch of the simulated sensor, m. MuJoCo takes pinhole
intrinsics as a sensor size plus focal length and principal point; only the
ratio to the pitch enters the projection, so any value gives the same image."""

_Q_OPENCV_MUJOCO = (0.0, 1.0, 0.0, 0.0)
"""The MuJoCo camera frame in the OpenCV one: a half turn about ``x``."""

_START_TIMEOUT_S = 120.0
"""How long :meth:`CameraRenderer.wait_ready` waits for the child's GL context, s."""

_ENV_LOCK = threading.Lock()


def mujoco_quat_from_opencv(q_parent_cv: object) -> np.ndarray:
    """The orientation of a MuJoCo camera whose OpenCV frame is ``q_parent_cv``.

    Args:
        q_parent_cv: the OpenCV camera frame (``z`` forward, ``x`` right,
            ``y`` down) in its parent, ``(w, x, y, z)``, unit.

    Returns:
        ``(4,)`` the MuJoCo camera frame (looking along ``-z``, ``+y`` up)
        in the same parent: ``q_parent_cv (x) (0, 1, 0, 0)``.
    """
    import mujoco

    q = np.asarray(q_parent_cv, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise ConfigError(f"camera orientation: expected a unit quaternion (w, x, y, z), got {q!r}")
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, q, np.asarray(_Q_OPENCV_MUJOCO))
    return out


def add_pinhole_camera(
    body: mujoco.MjsBody,
    name: str,
    p_body_cam: object,
    q_body_cam: object,
    intrinsics: CameraIntrinsics,
) -> mujoco.MjsCamera:
    """Add to ``body`` a camera with the pose and the exact pinhole model given.

    MuJoCo's offscreen renderer honours a camera's ``resolution``,
    ``sensor_size``, ``focal_pixel`` and ``principal_pixel`` (``fovy`` is
    then ignored). Its principal-point offset counts from the image centre
    toward the top left: OpenCV's ``(cx, cy)`` (pixel centres at integers) is
    ``principal_pixel = ((width - 1) / 2 - cx, (height - 1) / 2 - cy)``
    (measured, and pinned by ``tests/test_sim_camera.py``).

    Args:
        body: the body that carries the camera.
        name: the camera's name.
        p_body_cam: the camera origin in the body frame, ``(3,)``, m.
        q_body_cam: the camera frame in the body frame, OpenCV axes, ``(w, x, y, z)``.
        intrinsics: the pinhole model; the render is ``width x height``.

    Returns:
        The new camera.
    """
    p = np.asarray(p_body_cam, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ConfigError(
            f"camera {name!r}: expected a position of 3 finite numbers (m), got {p!r}"
        )
    k = intrinsics
    cam = body.add_camera(
        name=name, pos=p.tolist(), quat=mujoco_quat_from_opencv(q_body_cam).tolist()
    )
    cam.resolution = [int(k.width), int(k.height)]
    cam.sensor_size = [k.width * _PIXEL_PITCH_M, k.height * _PIXEL_PITCH_M]
    cam.focal_pixel = [float(k.fx), float(k.fy)]
    cam.principal_pixel = [0.5 * (k.width - 1) - float(k.cx), 0.5 * (k.height - 1) - float(k.cy)]
    return cam


def add_eye_in_hand_camera(
    spec: mujoco.MjSpec, handles: ArmHandles, camera: EyeInHandCamera, name: str
) -> str:
    """Put the eye-in-hand ``camera`` on the hand mount body of the arm ``handles`` names.

    The camera's pose in the mount body is the TCP site's pose there composed
    with the mounting: ``p = p_body_tcp + R_body_tcp p_tcp_cam``, ``q =
    q_body_tcp q_tcp_cam`` (OpenCV axes, then turned into MuJoCo's,
    :func:`mujoco_quat_from_opencv`), so the rendered view is the one the
    controller's calibration predicts from the TCP pose.

    Args:
        spec: the model being built (the arm already in it).
        handles: the arm's names (its ``tcp_site`` on its ``hand_body``).
        camera: the mounting and intrinsics.
        name: the camera's MuJoCo name.

    Returns:
        ``name``.

    Raises:
        ConfigError: no such site or body, or a TCP site that is not on the
            hand mount body itself.
    """
    import mujoco

    site = spec.site(handles.tcp_site)
    body = spec.body(handles.hand_body)
    if site is None or body is None:
        raise ConfigError(
            f"add_eye_in_hand_camera: the spec has no TCP site {handles.tcp_site!r} or hand "
            f"body {handles.hand_body!r}"
        )
    if site.parent.name != body.name or site.frame is not None:
        raise ConfigError(
            f"add_eye_in_hand_camera: expected the TCP site {handles.tcp_site!r} directly on "
            f"the hand body {handles.hand_body!r}, got it on {site.parent.name!r}"
        )
    if site.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
        raise ConfigError(
            f"add_eye_in_hand_camera: the TCP site {handles.tcp_site!r} is oriented by "
            f"{site.alt.type}; expected a quaternion"
        )
    q_body_tcp = np.asarray(site.quat, dtype=float)
    q_body_tcp = q_body_tcp / np.linalg.norm(q_body_tcp)
    offset = np.zeros(3)
    mujoco.mju_rotVecQuat(offset, np.asarray(camera.p_tcp_cam, dtype=float), q_body_tcp)
    q_body_cam = np.zeros(4)
    mujoco.mju_mulQuat(q_body_cam, q_body_tcp, np.asarray(camera.q_tcp_cam, dtype=float))
    add_pinhole_camera(
        body, name, np.asarray(site.pos, dtype=float) + offset, q_body_cam, camera.intrinsics
    )
    return name


# ----------------------------------------------------------------- the child


class _Offscreen:
    """One camera of a model, rendered offscreen: RGB and linear depth from one pass.

    Shadows and multisampling are off (``vis.quality.shadowsize = 0``,
    ``offsamples = 0``), sites are hidden: the camera sees geoms. Depth is
    read with MuJoCo's ``mjDEPTH_ZEROFAR`` map and turned into the distance
    along the optical axis with the near and far planes, as
    ``mujoco.Renderer`` does.
    """

    def __init__(self, model: Any, camera: str) -> None:
        import mujoco

        cam = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera))
        if cam < 0:
            raise ValueError(f"the model has no camera {camera!r}")
        if int(model.cam_projection[cam]) != int(mujoco.mjtProjection.mjPROJ_PERSPECTIVE):
            raise ValueError(f"camera {camera!r} is not a perspective camera")
        w, h = (int(v) for v in model.cam_resolution[cam])
        self.width, self.height = w, h
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = w
        model.vis.global_.offheight = h
        self.model = model
        self.data = mujoco.MjData(model)
        self._gl = mujoco.GLContext(w, h)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=10000)
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cam
        self._rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb = np.empty((h, w, 3), dtype=np.uint8)
        self._depth = np.empty((h, w), dtype=np.float32)
        extent = float(model.stat.extent)
        near = np.float32(model.vis.map.znear * extent)
        far = np.float32(model.vis.map.zfar * extent)
        self._c = float(np.float32(0.5) * (far + near) / (far - near) - np.float32(0.5))
        self._d = float(far * near / (far - near))

    def render(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(rgb (h, w, 3) uint8, depth (h, w) float32 m)`` of the model at ``qpos``."""
        import mujoco

        m, d = self.model, self.data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        mujoco.mjv_updateScene(
            m, d, self._option, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL.value, self._scene
        )
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._depth, self._rect, self._ctx)
        rgb = np.ascontiguousarray(self._rgb[::-1])  # OpenGL's rows run bottom-up
        raw = self._depth[::-1].astype(np.float64)
        depth = (self._d / (raw + self._c)).astype(np.float32)
        return rgb, depth

    def close(self) -> None:
        self._ctx.free()
        self._gl.free()


def _serve(conn: Connection, camera: str, sensor: CameraSensorParams | None, backend: str) -> None:
    """The child: import mujoco, receive the model, make the GL context, then render requests.

    The model comes over ``conn`` (pickled ``MjModel`` bytes), not as a
    process argument: a child that dies while it starts (a missing GL
    library, a main module that cannot be re-imported) must not leave the
    parent blocked writing megabytes of start-up data nobody reads. It
    ignores Ctrl-C (SIGINT goes to the whole process group): the parent gets
    the interrupt and closes the renderer, as after any other failure.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.environ["MUJOCO_GL"] = backend
        import mujoco  # noqa: F401  (here, after MUJOCO_GL is set)

        model = pickle.loads(conn.recv_bytes())
        if isinstance(model, tuple):  # ("close",): closed before it was needed
            conn.close()
            return
        view = _Offscreen(model, camera)
    except BaseException as exc:  # report why, whatever it is
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        finally:
            conn.close()
        return
    try:
        conn.send(("ready", view.width, view.height))
        while True:
            msg = conn.recv()
            if msg[0] != "render":
                break
            _, index, qpos, seed = msg
            t0 = time.perf_counter()
            rgb, depth = view.render(qpos)
            t1 = time.perf_counter()
            if sensor is not None:
                rng = None if seed is None else np.random.default_rng(seed)
                rgb, depth = corrupt_camera_frame(rgb, depth, sensor, rng)
            t2 = time.perf_counter()
            conn.send(("frame", index, t1 - t0, t2 - t1))
            # flat byte views: send_bytes would count a 3-D array's first axis only
            conn.send_bytes(np.ascontiguousarray(rgb).data.cast("B"))
            conn.send_bytes(np.ascontiguousarray(depth).data.cast("B"))
    except (EOFError, BrokenPipeError):
        pass  # the parent went away: stop quietly
    except BaseException as exc:
        try:
            conn.send(("error", f"rendering failed: {type(exc).__name__}: {exc}"))
        except OSError:
            pass
    finally:
        view.close()
        conn.close()


def _shutdown(proc: Any, conn: Connection) -> None:
    """Stop the child: ask, drain what it still sends, then terminate; always reap it.

    The child may be blocked sending a frame nobody collected (a frame is
    larger than a pipe's buffer), so the pipe is read until the child has
    gone or 5 s have passed.
    """
    try:
        conn.send(("close",))
    except (OSError, ValueError):
        pass
    deadline = time.monotonic() + 5.0
    try:
        while proc.is_alive() and time.monotonic() < deadline:
            if conn.poll(0.05):
                conn.recv_bytes()  # a frame nobody asked for any more: dropped
    except (EOFError, OSError):
        pass
    proc.join(timeout=max(0.0, deadline - time.monotonic()))
    if proc.is_alive():
        proc.terminate()
        proc.join(timeout=5.0)
    if proc.is_alive():
        proc.kill()
        proc.join()
    conn.close()


def _no_gl_message(backend: str, reason: str) -> str:
    return (
        "vision needs an OpenGL context for MuJoCo's offscreen renderer, and the camera "
        f"renderer process could not make one (MUJOCO_GL={backend!r}: {reason}). On a "
        "headless machine set MUJOCO_GL=egl (or osmesa) and install its libraries "
        "(libegl1 / libosmesa6), or run without vision."
    )


class CameraRenderer:
    """Renders one camera of a model in a child process, pipelined with the caller.

    :meth:`request` sends the joint positions to render and returns at once;
    :meth:`result` waits for that frame. The child renders requests in
    order, so a frame asked for at its capture tick and collected one
    camera period later costs the caller nothing unless the rendering took
    longer than the ticks in between.

    With ``sensor`` the child also turns each render into what the camera
    delivers (:func:`~handoverkit.sim.sensors.corrupt_camera_frame`: depth
    range, depth and colour noise seeded by the request's ``noise_seed``);
    without it the frames are the perfect render (depth in m along the
    optical axis, the far plane where nothing is hit).

    Use it as a context manager or call :meth:`close`; the child is a daemon
    and is also stopped when the renderer is garbage-collected, so no
    process outlives its renderer.

    Args:
        model: the compiled model (``MjModel``; pickled to the child, which
            builds its own copy and ``MjData``).
        camera: the camera's name in ``model``; the image size is its
            ``resolution``.
        sensor: the camera's range and noise, or ``None`` for perfect renders.
        gl_backend: the child's ``MUJOCO_GL``; ``None``: the parent's, or
            ``egl`` where it is unset.
        start_timeout_s: how long :meth:`wait_ready` waits for the child, s.

    Raises:
        ConfigError: no such camera, or one without pinhole intrinsics
            (:func:`add_pinhole_camera` gives them).
    """

    def __init__(
        self,
        model: Any,
        camera: str,
        *,
        sensor: CameraSensorParams | None = None,
        gl_backend: str | None = None,
        start_timeout_s: float = _START_TIMEOUT_S,
    ) -> None:
        import mujoco

        cam = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera))
        if cam < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ConfigError(f"CameraRenderer: the model has no camera {camera!r}; it has {names}")
        w, h = (int(v) for v in model.cam_resolution[cam])
        if not np.all(model.cam_sensorsize[cam] > 0) or w < 1 or h < 1:
            raise ConfigError(
                f"CameraRenderer: camera {camera!r} has no pinhole intrinsics and resolution "
                "(add it with add_pinhole_camera)"
            )
        if sensor is not None and not isinstance(sensor, CameraSensorParams):
            raise ConfigError(f"CameraRenderer.sensor: expected CameraSensorParams, got {sensor!r}")
        self.camera = camera
        self.width, self.height = w, h
        self.nq = int(model.nq)
        self.backend = gl_backend or os.environ.get("MUJOCO_GL") or "egl"
        self.start_timeout_s = float(start_timeout_s)
        self.render_s: list[float] = []
        """Seconds the child spent rendering each frame (RGB and depth, one pass)."""
        self.noise_s: list[float] = []
        """Seconds the child spent on each frame's depth range and noise."""
        self._model_bytes: bytes | None = pickle.dumps(model)  # sent by wait_ready
        self._ready = False
        self._closed = False
        self._requested: set[int] = set()
        self._done: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(
            target=_serve,
            args=(child, camera, sensor, self.backend),
            name=f"handoverkit-camera[{camera}]",
            daemon=True,
        )
        with _ENV_LOCK:  # the child imports mujoco with this MUJOCO_GL
            before = os.environ.get("MUJOCO_GL")
            os.environ["MUJOCO_GL"] = self.backend
            try:
                self._proc.start()
            finally:
                if before is None:
                    del os.environ["MUJOCO_GL"]
                else:
                    os.environ["MUJOCO_GL"] = before
        child.close()
        self._finalizer = weakref.finalize(self, _shutdown, self._proc, self._conn)

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return self._proc.pid

    def __enter__(self) -> CameraRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop and reap the child (idempotent); pending frames are dropped."""
        self._closed = True
        self._finalizer()

    def wait_ready(self) -> None:
        """Send the child the model (the first time) and wait until it has its GL context.

        Raises:
            NotAvailableError: it could not make one (the message says why and
                what to set), or it did not answer within ``start_timeout_s``.
        """
        if self._ready:
            return
        self._check_open()
        model, self._model_bytes = self._model_bytes, None
        if model is not None:
            try:
                self._conn.send_bytes(model)
            except OSError:
                pass  # the child has gone: its last message, if any, says why
        if not self._conn.poll(self.start_timeout_s):
            self.close()
            raise NotAvailableError(
                _no_gl_message(self.backend, f"no answer within {self.start_timeout_s:g} s")
            )
        msg = self._receive()
        if msg[0] != "ready":
            self.close()
            raise NotAvailableError(_no_gl_message(self.backend, str(msg[1])))
        self._ready = True

    def request(self, index: int, qpos: np.ndarray, noise_seed: int | None = None) -> None:
        """Ask for a render of the model at ``qpos`` ``(nq,)``; returns without waiting.

        Args:
            index: the caller's name for this frame (unique among pending ones).
            qpos: joint positions (copied).
            noise_seed: seed of this frame's noise (with ``sensor``).

        Raises:
            InputError: a wrong ``qpos`` shape or an index already pending.
            NotAvailableError: the child could not start or has stopped.
        """
        self._check_open()
        q = np.array(qpos, dtype=float)
        if q.shape != (self.nq,):
            raise InputError(
                f"CameraRenderer.request: qpos expected shape ({self.nq},), got {q.shape}"
            )
        if index in self._requested or index in self._done:
            raise InputError(f"CameraRenderer.request: frame {index} is already pending")
        self.wait_ready()
        try:
            self._conn.send(("render", int(index), q, noise_seed))
        except OSError:
            raise NotAvailableError(self._stopped_message()) from None
        self._requested.add(index)

    def result(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Wait for frame ``index``: ``(rgb (h, w, 3) uint8, depth_m (h, w) float32)``, read-only.

        Raises:
            InputError: no such frame was requested.
            NotAvailableError: the child failed or stopped.
        """
        self._check_open()
        done = self._done.pop(index, None)
        if done is not None:
            return done
        if index not in self._requested:
            raise InputError(f"CameraRenderer.result: frame {index} was never requested")
        while True:
            self._check_open()
            while not self._conn.poll(1.0):
                if not self._proc.is_alive():
                    raise NotAvailableError(self._stopped_message())
            msg = self._receive()
            if msg[0] != "frame":
                raise NotAvailableError(f"the camera renderer process failed: {msg[1]}")
            _, got, render_s, noise_s = msg
            h, w = self.height, self.width
            rgb = np.frombuffer(self._conn.recv_bytes(), dtype=np.uint8).reshape(h, w, 3)
            depth = np.frombuffer(self._conn.recv_bytes(), dtype=np.float32).reshape(h, w)
            self.render_s.append(float(render_s))
            self.noise_s.append(float(noise_s))
            self._requested.discard(got)
            if got == index:
                return rgb, depth
            self._done[got] = (rgb, depth)

    def _receive(self) -> tuple[Any, ...]:
        try:
            msg: tuple[Any, ...] = self._conn.recv()
        except (EOFError, OSError):
            raise NotAvailableError(self._stopped_message()) from None
        return msg

    def _check_open(self) -> None:
        if self._closed:
            raise NotAvailableError(f"CameraRenderer({self.camera!r}) is closed")

    def _stopped_message(self) -> str:
        self._proc.join(timeout=1.0)
        code = self._proc.exitcode
        if self._ready:
            return f"the camera renderer process of {self.camera!r} stopped (exit code {code})"
        return (
            f"the camera renderer process stopped (exit code {code}) before it answered; its "
            "traceback is on stderr. It is started with multiprocessing's spawn method, so the "
            "main module must be re-importable (a script file whose work is under "
            "'if __name__ == \"__main__\":', not code read from stdin), and vision needs an "
            f"OpenGL context there (MUJOCO_GL={self.backend!r}; on a headless machine set "
            "MUJOCO_GL=egl or osmesa)."
        )
