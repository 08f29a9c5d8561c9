"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def gl() -> None:
    """Skip (with the reason) where this machine cannot make an OpenGL context at all."""
    import mujoco

    from handoverkit.errors import NotAvailableError
    from handoverkit.perception.homography import CameraIntrinsics
    from handoverkit.sim.camera import CameraRenderer, add_pinhole_camera

    spec = mujoco.MjSpec()
    add_pinhole_camera(
        spec.worldbody, "probe", (0, 0, 0), (1, 0, 0, 0), CameraIntrinsics.d435i_320x240()
    )
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0], pos=[0, 0, 1])
    try:
        with CameraRenderer(spec.compile(), "probe") as r:
            r.wait_ready()
    except NotAvailableError as exc:
        pytest.skip(f"no OpenGL context on this machine: {exc}")
