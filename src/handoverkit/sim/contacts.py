"""Contact bookkeeping: who touches the object, with what wrench.

Once per physics step the world asks a :class:`ContactMonitor` for

* the wrench each party's hand applies on the object, about the object's
  centre of mass in the world frame (ground truth for scoring, seed 000
  eq. 2, and the source of the simulated tactile pads);
* each finger pad's normal and tangential force (what a tactile pad or a
  finger-force sensor measures);
* whether the object touches anything but the hands (a drop) and whether
  the two parties' bodies touch each other (a collision).

Forces come from MuJoCo's constraint solution. With an elliptic friction
cone the ``efc_force`` rows of a contact are exactly its force (normal, two
tangential, then torsional and rolling torques) in the contact frame, whose
first axis is the normal pointing from ``geom1`` to ``geom2``; the force acts
on ``geom2`` (and its opposite on ``geom1``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class PartyGeoms:
    """Geometry ids of one party: all of its geoms and its finger pads (in order)."""

    name: str
    geoms: frozenset[int]
    pads: tuple[int, ...]


@dataclass
class ContactState:
    """Result of one :meth:`ContactMonitor.update`."""

    wrench_on_object: dict[str, np.ndarray]  # party -> (6,) about the CoM, world
    touching: dict[str, bool]  # party -> touches the object
    pad_normal_N: dict[str, np.ndarray]  # party -> (n_pads,)
    pad_tangential_N: dict[str, np.ndarray]  # party -> (n_pads,)
    object_on_environment: bool
    parties_collide: bool


def subtree_geoms(model: mujoco.MjModel, body_id: int) -> frozenset[int]:
    """All geom ids attached to ``body_id`` and its descendants."""
    bodies = {body_id}
    for b in range(body_id + 1, model.nbody):
        if int(model.body_parentid[b]) in bodies:
            bodies.add(b)
    return frozenset(int(g) for g in range(model.ngeom) if int(model.geom_bodyid[g]) in bodies)


class ContactMonitor:
    """Classifies the contacts of one step; see the module docstring.

    Args:
        model: compiled model (elliptic cone expected; pyramidal cones are
            handled through ``mj_contactForce``).
        object_body: body id of the free object.
        parties: geoms of each party (at most a few).
    """

    def __init__(
        self, model: mujoco.MjModel, object_body: int, parties: Iterable[PartyGeoms]
    ) -> None:
        self.model = model
        self.object_body = int(object_body)
        self.parties = tuple(parties)
        self._object_geoms = subtree_geoms(model, self.object_body)
        n = model.ngeom
        # owner[g] = index of the party owning geom g, -1 for the environment,
        # -2 for the object.
        self._owner = np.full(n, -1, dtype=int)
        for i, p in enumerate(self.parties):
            self._owner[list(p.geoms)] = i
        self._owner[list(self._object_geoms)] = -2
        self._pad_of_geom = np.full(n, -1, dtype=int)
        for p in self.parties:
            for k, g in enumerate(p.pads):
                self._pad_of_geom[int(g)] = k
        self._names = tuple(p.name for p in self.parties)
        self._pads_per = tuple(len(p.pads) for p in self.parties)
        self._owner_list = self._owner.tolist()
        self._pad_list = self._pad_of_geom.tolist()
        self._elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._f6 = np.zeros(6)

    def update(self, data: mujoco.MjData) -> ContactState:
        """Classify ``data``'s current contacts (call after a step or mj_forward).

        A scalar loop over plain Python floats: with the dozen contacts of a
        handover it is several times faster than vectorised numpy, whose
        per-call overhead dominates at this size.
        """
        n_par = len(self.parties)
        wrench = [[0.0] * 6 for _ in range(n_par)]
        touching = [False] * n_par
        pad_n = [[0.0] * k for k in self._pads_per]
        pad_t = [[[0.0, 0.0, 0.0] for _ in range(k)] for k in self._pads_per]
        on_env = False
        collide = False
        ncon = data.ncon
        if ncon:
            con = data.contact
            owner = self._owner_list
            pad_of = self._pad_list
            geoms = con.geom.tolist()
            efc = data.efc_force
            cx, cy, cz = data.xipos[self.object_body].tolist()
            frames = None
            for i in range(ncon):
                g1, g2 = geoms[i]
                o1, o2 = owner[g1], owner[g2]
                if o1 >= 0 and o2 >= 0:
                    if o1 != o2:
                        collide = True
                    continue
                if (o1 == -2) == (o2 == -2):
                    continue  # neither touches the object, or the object itself
                other, g_party = (o2, g2) if o1 == -2 else (o1, g1)
                if other == -1:
                    on_env = True
                    continue
                if frames is None:
                    frames = con.frame.tolist()
                    poss = con.pos.tolist()
                    dims = con.dim.tolist()
                    adrs = con.efc_address.tolist()
                dim, adr = dims[i], adrs[i]
                if self._elliptic:
                    if adr < 0:
                        continue
                    f = efc[adr : adr + min(dim, 6)].tolist()
                else:
                    mujoco.mj_contactForce(self.model, data, i, self._f6)
                    f = self._f6.tolist()
                f += [0.0] * (6 - len(f))
                n0, n1, n2, t10, t11, t12, t20, t21, t22 = frames[i]
                fn, ft1, ft2 = f[0], f[1], f[2]
                # Force on geom2, rotated to world (frame rows: normal, tangent1, tangent2).
                sg = 1.0 if o2 == -2 else -1.0  # -> the party's force on the object
                tx = ft1 * t10 + ft2 * t20
                ty = ft1 * t11 + ft2 * t21
                tz = ft1 * t12 + ft2 * t22
                fx = sg * (fn * n0 + tx)
                fy = sg * (fn * n1 + ty)
                fz = sg * (fn * n2 + tz)
                px, py, pz = poss[i]
                rx, ry, rz = px - cx, py - cy, pz - cz
                m0, m1, m2 = f[3], f[4], f[5]
                w = wrench[other]
                w[0] += fx
                w[1] += fy
                w[2] += fz
                w[3] += ry * fz - rz * fy + sg * (m0 * n0 + m1 * t10 + m2 * t20)
                w[4] += rz * fx - rx * fz + sg * (m0 * n1 + m1 * t11 + m2 * t21)
                w[5] += rx * fy - ry * fx + sg * (m0 * n2 + m1 * t12 + m2 * t22)
                touching[other] = True
                k = pad_of[g_party]
                if k >= 0:
                    pad_n[other][k] += abs(fn)
                    pt = pad_t[other][k]
                    pt[0] += tx
                    pt[1] += ty
                    pt[2] += tz
        names = self._names
        return ContactState(
            wrench_on_object={n: np.array(wrench[i]) for i, n in enumerate(names)},
            touching={n: touching[i] for i, n in enumerate(names)},
            pad_normal_N={n: np.array(pad_n[i]) for i, n in enumerate(names)},
            pad_tangential_N={
                n: np.array([(a * a + b * b + c * c) ** 0.5 for a, b, c in pad_t[i]])
                for i, n in enumerate(names)
            },
            object_on_environment=on_env,
            parties_collide=collide,
        )
