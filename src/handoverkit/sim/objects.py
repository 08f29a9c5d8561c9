"""An :class:`~handoverkit.objects.ObjectSpec` as a MuJoCo free body.

The object is a **free body** (a free joint, never a weld: DESIGN.md,
"Simulation rules") with the exact mass and inertia of its spec and geoms
that carry its friction (see :mod:`handoverkit.objects` for the conventions).

A box also gets its tracking texture (seed 004 II-B,
:mod:`handoverkit.perception.textures`) on its ``-x`` face and the same
texture turned on its ``+x`` face (:func:`add_textured_faces`): visual-only
plates a fraction of a millimetre proud of the faces, with no mass and no
contacts, so the object's physics is what it is without them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import mujoco
import numpy as np

from handoverkit.errors import ConfigError
from handoverkit.objects import ObjectSpec
from handoverkit.perception.textures import TexturedFace, textured_face

__all__ = ["FACE_OFFSET_M", "ObjectHandles", "add_object", "add_textured_faces"]

FACE_OFFSET_M = 2e-4
"""How far a textured plate stands proud of its face, m: far above the depth
buffer's resolution at a camera's range (micrometres), far below what a
tracker or the depth noise resolves."""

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
        face_geoms: the visual-only textured plates (``-x`` face, then
            ``+x``), empty for objects without a planar face.
    """

    body: str
    joint: str
    geoms: tuple[str, ...]
    site_com: str
    site_grasp_giver: str
    site_grasp_receiver: str
    face_geoms: tuple[str, ...] = ()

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
    textured_faces: bool = True,
) -> ObjectHandles:
    """Add ``obj`` to ``spec`` as a free body at ``pos``, ``quat`` (world).

    The body gets a free joint (6 DoF, never welded), an explicit inertial
    (exactly ``obj.mass_kg`` at ``obj.p_obj_com`` with ``obj.inertia_com``; the
    geoms contribute no mass), one geom per part carrying ``obj.friction`` and
    ``obj.condim``, sites ``{name}/com``, ``{name}/grasp_giver``,
    ``{name}/grasp_receiver`` and, for a box, its textured plates
    (:func:`add_textured_faces`).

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
        textured_faces: add the textured plates (visual only; ``False`` builds
            the object as it was before they existed, for checks that they
            change nothing).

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
    faces = add_textured_faces(spec, body, obj, name=name) if textured_faces else ()
    return ObjectHandles(
        body=name,
        joint=f"{name}/free",
        geoms=tuple(geoms),
        site_com=f"{name}/com",
        site_grasp_giver=f"{name}/grasp_giver",
        site_grasp_receiver=f"{name}/grasp_receiver",
        face_geoms=faces,
    )


def add_textured_faces(
    spec: mujoco.MjSpec, body: mujoco.MjsBody, obj: ObjectSpec, *, name: str
) -> tuple[str, ...]:
    """Put ``obj``'s tracking texture on its ``-x`` face and the turned texture on its ``+x`` face.

    The faces are :func:`~handoverkit.perception.textures.textured_face`
    and its :meth:`~handoverkit.perception.textures.TexturedFace.turned`
    twin; a box has them, other objects get nothing. Each is a four-vertex
    mesh plate :data:`FACE_OFFSET_M` outside the face, its corners at the
    texture's outer pixel corners, with explicit texture coordinates that
    follow the texture-pixel -> face mapping of
    :mod:`handoverkit.perception.textures` exactly: texture coordinate
    ``(s, t)`` is the image point ``(s w, t h)`` (``t = 0`` the first row),
    and the plate's corner ``centre + (s - 1/2) width_m u_axis + (t - 1/2)
    height_m v_axis`` carries it. The texture goes in as ``MjsTexture`` data
    (no files), in linear colour, on a matte material (no specular, no
    reflection). The plates are visual only: ``contype = conaffinity = 0``,
    no mass (the body's inertial is explicit), no shadow of their own.

    Args:
        spec: the model being built.
        body: the object's body.
        obj: the object.
        name: prefix of the texture, material, mesh and geom names.

    Returns:
        The plates' geom names (``-x`` face first), or ``()``.
    """
    face = textured_face(obj)
    if face is None:
        return ()
    tex = face.texture()
    h, w = tex.shape[:2]
    texture = spec.add_texture(
        name=f"{name}/face_texture",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        colorspace=mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR,
        width=w,
        height=h,
        nchannel=3,
    )
    texture.data = np.ascontiguousarray(tex, dtype=np.uint8).tobytes()
    material = spec.add_material(
        name=f"{name}/face_material",
        rgba=[1.0, 1.0, 1.0, 1.0],
        specular=0.0,
        shininess=0.0,
        reflectance=0.0,
        emission=0.0,
    )
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture.name
    geoms = []
    for side, f in (("minus_x", face), ("plus_x", face.turned())):
        mesh = spec.add_mesh(name=f"{name}/face_{side}")
        mesh.uservert = _plate_corners(f).ravel().tolist()
        # corners: (s, t) = (0, 0), (1, 0), (1, 1), (0, 1); wound to face outward
        mesh.usertexcoord = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0]
        mesh.userface = [0, 2, 1, 0, 3, 2]
        mesh.userfacetexcoord = [0, 2, 1, 0, 3, 2]
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # a plate has no volume
        gname = f"{name}/face_{side}"
        body.add_geom(
            name=gname,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh.name,
            material=material.name,
            contype=0,
            conaffinity=0,
            mass=0.0,
            castshadow=False,
        )
        geoms.append(gname)
    return tuple(geoms)


def _plate_corners(face: TexturedFace) -> np.ndarray:
    """Plate corners, object frame ``(4, 3)``: texture ``(s, t)`` = (0,0), (1,0), (1,1), (0,1)."""
    half_u = 0.5 * face.width_m * face.u_axis
    half_v = 0.5 * face.height_m * face.v_axis
    out = face.centre + FACE_OFFSET_M * face.normal
    return np.array(
        [out - half_u - half_v, out + half_u - half_v, out + half_u + half_v, out - half_u + half_v]
    )
