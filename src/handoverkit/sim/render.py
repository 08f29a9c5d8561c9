"""Offscreen rendering of a finished trial into an MP4.

The world keeps the joint state at 30 frames per second while it runs
(:attr:`handoverkit.sim.world.WorldResult.frames`); rendering replays those
states through ``mj_forward`` and MuJoCo's offscreen renderer, so it never
touches the physics of the trial. Headless machines need ``MUJOCO_GL=egl``
(Mesa's software EGL works) or ``osmesa``; where no OpenGL context can be
made, :func:`render_video` returns a clear note instead of failing the run.
Encoding uses ``imageio-ffmpeg`` (the ``video`` extra), which ships its own
ffmpeg binary in the wheel.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

FPS = 30


def render_video(
    scene: Any,
    frames: list[tuple[float, np.ndarray]],
    path: str | os.PathLike[str],
    *,
    width: int = 960,
    height: int = 540,
    camera: str = "side",
    inset_camera: str | None = None,
) -> tuple[Path | None, str]:
    """Render ``frames`` (``(t, qpos)`` pairs) of ``scene`` to an MP4 at ``path``.

    With ``inset_camera`` (a robot's eye-in-hand camera, ``"robot/eye_in_hand"``)
    its view of the same state is drawn in the top-right corner at its own
    resolution (noise-free: what the camera sees, not the frame the controller
    got), framed in white.

    Returns:
        ``(path, "")`` on success, or ``(None, reason)`` when there is no GL
        context or no encoder; the file is written atomically (temporary
        name, then rename), so a failed render leaves no partial video.
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        return None, (
            "video skipped: imageio-ffmpeg is not installed (pip install 'handoverkit[video]')"
        )
    if not frames:
        return None, "video skipped: the trial recorded no frames"
    os.environ.setdefault("MUJOCO_GL", "egl")
    m = scene.model
    d = mujoco.MjData(m)
    inset = None
    try:
        renderer = mujoco.Renderer(m, height=height, width=width)
        if inset_camera is not None:
            cid = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, inset_camera))
            if cid < 0:
                renderer.close()
                return None, f"video skipped: no camera {inset_camera!r} in the scene"
            iw, ih = (int(v) for v in m.cam_resolution[cid])
            if not (0 < iw < width and 0 < ih < height):
                iw, ih = width // 3, height // 3
            inset = mujoco.Renderer(m, height=ih, width=iw)
    except Exception as exc:  # no GL context: EGL/OSMesa missing, no display
        reason = f"{type(exc).__name__}: {exc}"
        return None, f"video skipped: no OpenGL context ({reason}); try MUJOCO_GL=egl"
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.mp4")
    try:
        writer = imageio_ffmpeg.write_frames(
            str(tmp), (width, height), fps=FPS, codec="libx264", pix_fmt_out="yuv420p", quality=7
        )
        writer.send(None)
        for _, qpos in frames:
            d.qpos[:] = qpos
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera=camera)
            image = renderer.render()
            if inset is not None:
                inset.update_scene(d, camera=inset_camera)
                view = inset.render()
                image = image.copy()
                h, w = view.shape[:2]
                image[6 : 6 + h + 4, width - w - 10 : width - 6] = 255  # the frame
                image[8 : 8 + h, width - w - 8 : width - 8] = view
            writer.send(np.ascontiguousarray(image))
        writer.close()
        os.replace(tmp, path)
    except Exception as exc:
        tmp.unlink(missing_ok=True)
        return None, f"video skipped: rendering failed ({type(exc).__name__}: {exc})"
    finally:
        renderer.close()
        if inset is not None:
            inset.close()
    return path, ""
