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

Two implementations compute the same thing: the scalar Python loop of
:meth:`ContactMonitor.update` with ``compiled=False`` is the reference; the
default (:mod:`handoverkit.jit`) is a numba kernel over the raw contact arrays
that writes into the monitor's preallocated buffers. With the kernel, the
:class:`ContactState` returned is the same object each time, updated in place:
it is valid until the next ``update()``; copy what you keep.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from handoverkit import jit


@dataclass(frozen=True)
class PartyGeoms:
    """Geometry ids of one party: all of its geoms and its finger pads (in order)."""

    name: str
    geoms: frozenset[int]
    pads: tuple[int, ...]


@dataclass
class ContactState:
    """Result of one :meth:`ContactMonitor.update`.

    Valid until the next ``update()`` of the monitor that returned it: the
    compiled path updates one state (its dicts and arrays) in place, so a
    caller copies what it keeps and never writes into it.
    """

    wrench_on_object: dict[str, np.ndarray]  # party -> (6,) about the CoM, world
    touching: dict[str, bool]  # party -> touches the object
    pad_normal_N: dict[str, np.ndarray]  # party -> (n_pads,)
    pad_tangential_N: dict[str, np.ndarray]  # party -> (n_pads,)
    object_on_environment: bool
    parties_collide: bool


@jit.njit
def _classify(
    efc_force: np.ndarray,
    geom: np.ndarray,
    frame: np.ndarray,
    pos: np.ndarray,
    dim: np.ndarray,
    efc_address: np.ndarray,
    xipos: np.ndarray,
    body: int,
    table: np.ndarray,
    out: np.ndarray,
    n_pad: int,
    half: float,
) -> int:
    """The reference loop of :meth:`ContactMonitor.update` (elliptic cones) as a kernel.

    Args:
        efc_force: ``data.efc_force``, ``(nefc,)``.
        geom, frame, pos, dim, efc_address: ``data.contact``'s fields, ``(ncon, ...)``.
        xipos: ``data.xipos``, ``(nbody, 3)``; row ``body`` is the object's CoM.
        body: the object's body id.
        table: ``(2, ngeom)`` int: each geom's owner (party index, -1 environment,
            -2 object) and its pad slot (-1: not a pad).
        out: ``(6 n_par + 5 n_pad,)`` output, overwritten: the wrench of each
            party, each pad's normal force, its tangential force, then scratch.
        n_pad: number of pad slots.
        half: 0.5, the exponent of the pads' tangential norm. Passed at run
            time so the compiler keeps libm's ``pow`` (what the reference's
            ``** 0.5`` calls) instead of a ``sqrt`` that differs in the last bit.

    Returns:
        Flags: bit 0 object on the environment, bit 1 parties collide, bit
        ``2 + i`` party ``i`` touches the object.
    """
    n_out = out.shape[0]
    for j in range(n_out):
        out[j] = 0.0
    pn = n_out - 5 * n_pad  # = 6 n_par
    pt = pn + n_pad
    ps = pt + n_pad
    nefc = efc_force.shape[0]
    cx, cy, cz = xipos[body, 0], xipos[body, 1], xipos[body, 2]
    flags = 0
    for i in range(geom.shape[0]):
        g1, g2 = geom[i, 0], geom[i, 1]  # -1 (a flex) wraps around, as in the reference
        o1, o2 = table[0, g1], table[0, g2]
        if o1 >= 0 and o2 >= 0:
            if o1 != o2:
                flags |= 2
            continue
        if (o1 == -2) == (o2 == -2):
            continue
        if o1 == -2:
            other, g_party = o2, g2
        else:
            other, g_party = o1, g1
        if other == -1:
            flags |= 1
            continue
        adr = efc_address[i]
        if adr < 0:
            continue
        n = min(dim[i], 6, nefc - adr)  # efc_force[adr : adr + min(dim, 6)], zero-padded
        fn = efc_force[adr] if n > 0 else 0.0
        ft1 = efc_force[adr + 1] if n > 1 else 0.0
        ft2 = efc_force[adr + 2] if n > 2 else 0.0
        m0 = efc_force[adr + 3] if n > 3 else 0.0
        m1 = efc_force[adr + 4] if n > 4 else 0.0
        m2 = efc_force[adr + 5] if n > 5 else 0.0
        n0, n1, n2 = frame[i, 0], frame[i, 1], frame[i, 2]
        t10, t11, t12 = frame[i, 3], frame[i, 4], frame[i, 5]
        t20, t21, t22 = frame[i, 6], frame[i, 7], frame[i, 8]
        sg = 1.0 if o2 == -2 else -1.0
        tx = ft1 * t10 + ft2 * t20
        ty = ft1 * t11 + ft2 * t21
        tz = ft1 * t12 + ft2 * t22
        fx = sg * (fn * n0 + tx)
        fy = sg * (fn * n1 + ty)
        fz = sg * (fn * n2 + tz)
        rx, ry, rz = pos[i, 0] - cx, pos[i, 1] - cy, pos[i, 2] - cz
        w = 6 * other
        out[w] += fx
        out[w + 1] += fy
        out[w + 2] += fz
        out[w + 3] += ry * fz - rz * fy + sg * (m0 * n0 + m1 * t10 + m2 * t20)
        out[w + 4] += rz * fx - rx * fz + sg * (m0 * n1 + m1 * t11 + m2 * t21)
        out[w + 5] += rx * fy - ry * fx + sg * (m0 * n2 + m1 * t12 + m2 * t22)
        flags |= 4 << other
        k = table[1, g_party]
        if k >= 0:
            out[pn + k] += abs(fn)
            out[ps + 3 * k] += tx
            out[ps + 3 * k + 1] += ty
            out[ps + 3 * k + 2] += tz
    for k in range(n_pad):
        a, b, c = out[ps + 3 * k], out[ps + 3 * k + 1], out[ps + 3 * k + 2]
        out[pt + k] = (a * a + b * b + c * c) ** half
    return flags


def _warm_up_classify() -> None:
    """Compile (or load) both layouts ``data.contact`` hands over.

    One contact gives contiguous views, several give strided ones (rows of
    the ``mjContact`` struct array): two specialisations.
    """
    table = np.array([[-1, 0, -2, 1], [-1, 0, -1, 0]], dtype=np.int64)
    out = np.zeros(6 * 2 + 5 * 1)
    xipos = np.zeros((3, 3))
    efc = np.ones(8)
    for rows, step in ((1, 1), (2, 2)):
        n = rows * step
        geom = np.tile(np.array([[1, 2, 0, 0]], dtype=np.int32), (n, 1))[::step, :2]
        frame = np.tile(np.eye(3).ravel(), (n, 2))[::step, :9]
        pos = np.zeros((n, 4))[::step, :3]
        dim = np.full(n, 4, dtype=np.int32)[::step]
        adr = np.zeros(n, dtype=np.int32)[::step]
        _classify(efc, geom, frame, pos, dim, adr, xipos, 2, table, out, 1, 0.5)


jit.on_warm_up(_warm_up_classify)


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
        compiled: use the numba kernel (``None``: :data:`handoverkit.jit.ENABLED`);
            ``False`` runs the reference loop. Pyramidal cones, and pads listed
            by a party that does not own them, always run the reference.

    Raises:
        NotAvailableError: ``compiled=True`` without numba.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        object_body: int,
        parties: Iterable[PartyGeoms],
        *,
        compiled: bool | None = None,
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
        self._compiled = jit.use_compiled(compiled) and self._elliptic and self._pads_regular()
        if self._compiled:
            self._init_buffers()

    def _pads_regular(self) -> bool:
        """Whether each pad geom a party can touch with is listed only by its owner.

        The kernel keeps one slot per listed pad; a pad geom owned by another
        party (a malformed :class:`PartyGeoms`) keeps the reference loop and
        its behaviour.
        """
        lister = np.full(self.model.ngeom, -1, dtype=int)
        for i, p in enumerate(self.parties):
            lister[[int(g) for g in p.pads]] = i
        own = self._owner
        touchable = (self._pad_of_geom >= 0) & (own >= 0)
        return bool(np.all(own[touchable] == lister[touchable]))

    def _init_buffers(self) -> None:
        """Tables and output buffer of the kernel, and the state it updates in place."""
        n_par = len(self.parties)
        offsets = np.concatenate(([0], np.cumsum(self._pads_per, dtype=int)))
        n_pad = int(offsets[-1])
        slot = np.full(self.model.ngeom, -1, dtype=np.int64)
        for i, p in enumerate(self.parties):
            for k, g in enumerate(p.pads):
                slot[int(g)] = offsets[i] + k
        # Rows: owner of each geom, global pad slot of each geom (-1: not a pad).
        self._table = np.ascontiguousarray(np.stack((self._owner, slot)), dtype=np.int64)
        self._n_pad = n_pad
        # [wrench (n_par, 6) | pad normal (n_pad) | pad tangential (n_pad) | scratch (n_pad, 3)]
        self._out = np.zeros(6 * n_par + 5 * n_pad)
        out = self._out
        pn, pt = 6 * n_par, 6 * n_par + n_pad
        self._state = ContactState(
            wrench_on_object={n: out[6 * i : 6 * i + 6] for i, n in enumerate(self._names)},
            touching={n: False for n in self._names},
            pad_normal_N={
                n: out[pn + offsets[i] : pn + offsets[i + 1]] for i, n in enumerate(self._names)
            },
            pad_tangential_N={
                n: out[pt + offsets[i] : pt + offsets[i + 1]] for i, n in enumerate(self._names)
            },
            object_on_environment=False,
            parties_collide=False,
        )
        self._flags = 0
        self._touch_bits = tuple((n, 4 << i) for i, n in enumerate(self._names))
        self._data: mujoco.MjData | None = None  # the last data the kernel accepted
        self._tail: tuple = ()  # its xipos (a view that never moves), the object, tables, output
        # The kernel's arguments after efc_force (data.contact's fields, then
        # self._tail), valid while data.ncon == self._ncon.
        self._args: tuple = ()
        self._ncon = -1
        self._views_move = False  # data.contact's fields moved: fetch them every time

    def _accept(self, data: mujoco.MjData) -> bool:
        """Whether ``data`` has this model's sizes (the kernel does not check indices).

        Checked once per data object; data of another model runs the reference
        loop, with its errors.
        """
        xipos = data.xipos
        ok = data.geom_xpos.shape[0] == self.model.ngeom and xipos.shape[0] == self.model.nbody
        if ok:
            self._data = data
            self._tail = (xipos, self.object_body, self._table, self._out, self._n_pad, 0.5)
            self._args, self._ncon = (), -1
        return ok

    def _views(self, data: mujoco.MjData, ncon: int) -> tuple:
        """The kernel's arguments after efc_force for ``ncon`` contacts.

        MuJoCo keeps the contacts at the start of the data's arena
        (``mj_clearEfc``: ``d->contact = d->arena``), so the views of their
        fields stay valid while the number of contacts does not change; they
        are fetched again when it does. Should a new view ever start elsewhere
        than the last one, the views are fetched on every call from then on.
        """
        con = data.contact
        geom = con.geom
        if self._args:  # the last views (of at least one contact)
            if geom.__array_interface__["data"][0] != self._args[0].__array_interface__["data"][0]:
                self._views_move = True
        self._args = (geom, con.frame, con.pos, con.dim, con.efc_address, *self._tail)
        self._ncon = -1 if self._views_move else ncon
        return self._args

    def update(self, data: mujoco.MjData) -> ContactState:
        """Classify ``data``'s current contacts (call after a step or mj_forward).

        Returns:
            The state of this step, valid until the next ``update()`` (the
            compiled path returns the same object each time, updated in place).
        """
        if not self._compiled:
            return self._update_reference(data)
        if data is not self._data and not self._accept(data):
            return self._update_reference(data)
        ncon = data.ncon
        if ncon:
            args = self._args if ncon == self._ncon else self._views(data, ncon)
            flags = _classify(data.efc_force, *args)
        else:
            self._out.fill(0.0)
            flags = 0
        if flags != self._flags:
            self._flags = flags
            st = self._state
            st.object_on_environment = bool(flags & 1)
            st.parties_collide = bool(flags & 2)
            touching = st.touching
            for n, bit in self._touch_bits:
                touching[n] = bool(flags & bit)
        return self._state

    def _update_reference(self, data: mujoco.MjData) -> ContactState:
        """The reference: a scalar loop over plain Python floats, a fresh state each call.

        With the dozen contacts of a handover it is several times faster than
        vectorised numpy, whose per-call overhead dominates at this size.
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
