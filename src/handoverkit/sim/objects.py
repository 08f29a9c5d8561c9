"""An :class:`~handoverkit.objects.ObjectSpec` as a MuJoCo free body.

The object is a **free body** (a free joint, never a weld: DESIGN.md,
"Simulation rules") with the exact mass and inertia of its spec and geoms
that carry its friction (see :mod:`handoverkit.objects` for the conventions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import mujoco
import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.objects import ObjectSpec

__all__ = ["ObjectHandles", "add_object"]

_MJ_GEOM = {
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
}
# Quaternion turning MuJoCo's local z (the cylinder/capsule axis) onto the named axis.
_AXIS_QUAT = {
    "z": (1.0, 0.0, 0.0, 0.0),
    "x": (math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0),
    "y": (math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0),
}


@dataclass(frozen=True)
class ObjectHandles:
    """Names of what :func:`add_object` created (resolve ids after compiling).

    Attributes:
        body: the object's body (free).
        joint: its free joint.
        geoms: its collision geoms, primary part first.
        site_com: site at the CoM.
        site_grasp_giver: site at the giver's grasp point.
        site_grasp_receiver: site at the receiver's grasp point.
    """

    body: str
    joint: str
    geoms: tuple[str, ...]
    site_com: str
    site_grasp_giver: str
    site_grasp_receiver: str

    def body_id(self, model: mujoco.MjModel) -> int:
        """Body id in a compiled model."""
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.body))

    def geom_ids(self, model: mujoco.MjModel) -> tuple[int, ...]:
        """Geom ids in a compiled model, in :attr:`geoms` order."""
        return tuple(int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)) for g in self.geoms)

    def qpos_adr(self, model: mujoco.MjModel) -> int:
        """Address of the free joint's 7 ``qpos`` entries (position, quaternion)."""
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, self.joint)
        return int(model.jnt_qposadr[j])


def add_object(
    spec: mujoco.MjSpec,
    obj: ObjectSpec,
    *,
    name: str = "object",
    pos: object = (0.0, 0.0, 0.0),
    quat: object = (1.0, 0.0, 0.0, 0.0),
    priority: int = 1,
    solref: tuple[float, float] = (0.005, 1.0),
    solimp: tuple[float, ...] = (0.99, 0.999, 0.001, 0.5, 2.0),
    rgba: tuple[float, float, float, float] = (0.2, 0.5, 0.9, 1.0),
) -> ObjectHandles:
    """Add ``obj`` to ``spec`` as a free body at ``pos``, ``quat`` (world).

    The body gets a free joint (6 DoF, never welded), an explicit inertial
    (exactly ``obj.mass_kg`` at ``obj.p_obj_com`` with ``obj.inertia_com``; the
    geoms contribute no mass), one geom per part carrying ``obj.friction`` and
    ``obj.condim``, and sites ``{name}/com``, ``{name}/grasp_giver``,
    ``{name}/grasp_receiver``.

    Args:
        spec: the model being built.
        obj: the object.
        name: body name and prefix of its elements.
        pos: position of the object frame's origin, ``(3,)``, m.
        quat: orientation ``(w, x, y, z)``.
        priority: contact priority of the object's geoms (1: the object's
            friction, solref and solimp are those of all its contacts; 0:
            MuJoCo's mixing rules, max for friction).
        solref: contact ``(timeconst s, dampratio)``. The default, stiffer
            than MuJoCo's ``(0.02, 1)``, with ``solimp`` near 1, keeps a
            friction grasp from creeping: with MuJoCo's defaults a 0.556 kg
            bottle held at 13 N creeps about 2 mm/s in a two-pad grasp, with
            these about 0.1 mm/s (measured, 1 ms steps, elliptic cone,
            impratio 10); ``timeconst`` must stay >= 2 timesteps.
        solimp: contact impedance ``(dmin, dmax, width m, midpoint, power)``.
        rgba: colour.

    Returns:
        The names of the created elements.
    """
    p = np.asarray(pos, dtype=float)
    q = np.asarray(quat, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ConfigError(f"add_object.pos: expected 3 finite numbers (m), got {pos!r}")
    if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-6:
        raise ConfigError(f"add_object.quat: expected a unit quaternion (w, x, y, z), got {quat!r}")
    body = spec.worldbody.add_body(name=name, pos=p.tolist(), quat=q.tolist())
    body.add_freejoint(name=f"{name}/free")
    body.explicitinertial = True
    body.mass = obj.mass_kg
    # ObjectSpec.__post_init__ sets both (None only as constructor arguments)
    p_obj_com = cast("tuple[float, float, float]", obj.p_obj_com)
    body.ipos = list(p_obj_com)
    J = cast("tuple[tuple[float, float, float], ...]", obj.inertia_com)
    body.fullinertia = [J[0][0], J[1][1], J[2][2], J[0][1], J[0][2], J[1][2]]
    geoms = []
    for i, part in enumerate(obj.all_parts):
        gname = f"{name}/geom{i}"
        if part.geometry == "box":
            size = [0.5 * v for v in part.size_m]
            gquat = _AXIS_QUAT["z"]
        else:
            r, length = part.size_m
            half = 0.5 * length if part.geometry == "cylinder" else 0.5 * length - r
            size = [r, half, 0.0]
            gquat = _AXIS_QUAT[part.axis]
        body.add_geom(
            name=gname,
            type=_MJ_GEOM[part.geometry],
            size=size,
            pos=list(part.p_obj_part),
            quat=list(gquat),
            friction=list(obj.friction),
            condim=obj.condim,
            priority=int(priority),
            solref=list(solref),
            solimp=list(solimp),
            mass=0.0,
            rgba=list(rgba),
        )
        geoms.append(gname)
    body.add_site(name=f"{name}/com", pos=list(p_obj_com), size=[0.005, 0, 0])
    body.add_site(name=f"{name}/grasp_giver", pos=list(obj.grasp_offset_giver), size=[0.004, 0, 0])
    body.add_site(
        name=f"{name}/grasp_receiver", pos=list(obj.grasp_offset_receiver), size=[0.004, 0, 0]
    )
    return ObjectHandles(
        body=name,
        joint=f"{name}/free",
        geoms=tuple(geoms),
        site_com=f"{name}/com",
        site_grasp_giver=f"{name}/grasp_giver",
        site_grasp_receiver=f"{name}/grasp_receiver",
    )
