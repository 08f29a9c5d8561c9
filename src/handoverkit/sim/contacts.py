"""Contact bookkeeping: who touches the object, with what wrench, and what each finger pad feels.

Once per physics step the world asks a :class:`ContactMonitor` for

* the wrench each party's hand applies on the object, about the object's
  centre of mass in the world frame (ground truth for scoring, seed 000
  eq. 2), and whether each party touches the object;
* each finger pad's normal and tangential force, its full contact wrench
  in the pad's frame (what a 6-D tactile fingertip such as seed 004's
  SUNTouch measures, II-A), and the force of that wrench in the world frame
  (``pad_force_world_N``): the sum over *every* contact on the pad geom (the
  object, another party's hand or body, the party's own other geoms, the
  environment). Which body the pad touched is not part of the reading; it is
  ground truth, kept in ``touching`` and ``wrench_on_object``;
* whether the object touches anything but the parties and the shelf (a
  drop), whether it touches the shelf (``shelf_geoms``: a place to stand,
  not a drop; seed 004 IV), and whether two different parties' geoms touch
  each other (a collision).

Any number of parties, with any names (``PartyGeoms``); a party is a set of
geoms (typically a body's subtree, :func:`subtree_geoms`) and its pads.

Forces come from MuJoCo's constraint solution. With an elliptic friction
cone the ``efc_force`` rows of a contact are exactly its force (normal, two
tangential, then torsional and rolling torques) in the contact frame, whose
first axis is the normal pointing from ``geom1`` to ``geom2``; the force acts
on ``geom2`` (and its opposite on ``geom1``). A pad's normal force is the sum
of ``|f_n|`` over its contacts; its tangential force is the norm of the sum of
the tangential forces on it (world frame). A flex (geom id -1) counts as the
environment.

Pad wrench (``pad_wrench``, per pad ``[f_n, f_t1, f_t2, tau_n, tau_1, tau_2]``,
N and N m): the wrench the pad *exerts* on whatever it touches, summed over
its contacts, about the pad geom's centre, in the pad frame ``(n, t1, t2)``
(:attr:`PartyGeoms.pad_axes`, right-handed, ``n`` the pad's inward normal,
pointing from the pad toward what it grips). So ``f_n > 0`` while the pad
presses, and ``tau_n > 0`` when the pad twists what it holds positively about
``n``; the reaction on the sensor is the negative. Each contact adds its
force ``F`` (normal and tangential) at its point ``p`` and its torsional and
rolling torques ``M`` (condim 4 and 6): ``sum M + (p - c) x F``, ``c`` the pad
centre, then the world vectors are projected on the pad axes.

Two implementations compute the same thing: the scalar Python loop of
:meth:`ContactMonitor.update` with ``compiled=False`` is the reference; the
default (:mod:`handoverkit.jit`) is a numba kernel, :func:`_classify`, over
the raw contact arrays, with the monitor's tables and outputs packed as
:data:`LAYOUT` says. With the kernel, the :class:`ContactState` returned is
the same object each time, updated in place: it is valid until the next
``update()``; copy what you keep.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError


@dataclass(frozen=True)
class PartyGeoms:
    """Geometry ids of one party: all of its geoms and its finger pads (in order).

    Attributes:
        name: the party's name.
        geoms: every geom of the party.
        pads: its finger pad geoms, in the order of the readings.
        pad_axes: per pad, the rows ``(n, t1, t2)`` (9 numbers) of its frame in
            the pad geom's local frame: orthonormal, right-handed, ``n`` the
            inward normal (see :func:`facing_pad_axes`). Empty: each pad's
            geom frame (``n`` its local x).
    """

    name: str
    geoms: frozenset[int]
    pads: tuple[int, ...]
    pad_axes: tuple[tuple[float, ...], ...] = ()

    def axes(self) -> np.ndarray:
        """``pad_axes`` as ``(n_pads, 9)`` (identity rows where empty), checked.

        Raises:
            ConfigError: not one orthonormal right-handed frame per pad.
        """
        if not self.pad_axes:
            return np.tile(np.eye(3).ravel(), (len(self.pads), 1))
        a = np.asarray(self.pad_axes, dtype=float)
        where = f"PartyGeoms({self.name!r}).pad_axes"
        if a.shape != (len(self.pads), 9):
            raise ConfigError(f"{where}: expected shape ({len(self.pads)}, 9), got {a.shape}")
        R = a.reshape(-1, 3, 3)
        if not (
            np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9)
            and np.all(np.linalg.det(R) > 0)
        ):
            raise ConfigError(f"{where}: expected orthonormal right-handed rows, got {a!r}")
        return a


@dataclass
class ContactState:
    """Result of one :meth:`ContactMonitor.update`.

    Valid until the next ``update()`` of the monitor that returned it: the
    compiled path updates one state (its dicts and arrays) in place, so a
    caller copies what it keeps and never writes into it.
    """

    wrench_on_object: dict[str, np.ndarray]  # party -> (6,) about the CoM, world, N and N m
    touching: dict[str, bool]  # party -> touches the object
    pad_normal_N: dict[str, np.ndarray]  # party -> (n_pads,), every contact on each pad
    pad_tangential_N: dict[str, np.ndarray]  # party -> (n_pads,), every contact on each pad
    # party -> (n_pads, 6): [f_n, f_t1, f_t2, tau_n, tau_1, tau_2] the pad exerts, pad
    # frame, about the pad centre (module docstring), N and N m
    pad_wrench: dict[str, np.ndarray]
    # party -> (n_pads, 3): the force each pad exerts on whatever it touches, world frame,
    # N (the force of ``pad_wrench``, not projected on the pad axes)
    pad_force_world_N: dict[str, np.ndarray]
    object_on_environment: bool  # the object touches a geom of no party and not of the shelf
    parties_collide: bool  # geoms of two different parties touch
    object_on_shelf: bool = False  # the object touches a shelf geom (never a drop)


ENVIRONMENT = -1
"""Owner of a geom no party lists (and of a flex)."""
OBJECT = -2
"""Owner of the object's geoms."""
SHELF = -3
"""Owner of the shelf's geoms (``ContactMonitor(shelf_geoms=...)``)."""
MAX_COMPILED_PARTIES = 60
"""The kernel reports "party i touches the object" as bit ``3 + i`` of an int64."""

LAYOUT = jit.Layout(
    # int64: the object's body, the number of pads, per geom its owner (party
    # index, ENVIRONMENT, OBJECT or SHELF) and its pad slot (-1: not a pad), per pad its geom
    table=(
        ("object_body", ()), ("n_pads", ()), ("owner", ("geoms",)), ("pad", ("geoms",)),
        ("pad_geom", ("pads",)),
    ),
    # float64, fixed: per pad the rows (n, t1, t2) of its frame in its geom's frame
    axes=(("pad_axes", ("pads", 9)),),
    # float64, overwritten by each update: the wrench of each party on the object,
    # each pad's normal and tangential force, the sum of its tangential forces, the
    # wrench it exerts (world, about its centre), then that wrench in its frame
    out=(
        ("wrench", ("parties", 6)), ("pad_normal", ("pads",)), ("pad_tangential", ("pads",)),
        ("pad_force", ("pads", 3)), ("pad_wrench_world", ("pads", 6)),
        ("pad_wrench", ("pads", 6)),
    ),
)  # fmt: skip
"""The one layout of the contact kernel's table and output."""

_BODY, _N_PADS, _OWNER, _PAD, _PAD_GEOM, _AXES = map(
    LAYOUT.index, ("object_body", "n_pads", "owner", "pad", "pad_geom", "pad_axes")
)
_WRENCH, _PAD_N, _PAD_T, _PAD_F, _PAD_WW, _PAD_W = map(
    LAYOUT.index,
    ("wrench", "pad_normal", "pad_tangential", "pad_force", "pad_wrench_world", "pad_wrench"),
)


@jit.njit
def _classify(
    efc_force: np.ndarray,
    contact: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    xipos: np.ndarray,
    geom_pose: tuple[np.ndarray, np.ndarray],
    table: np.ndarray,
    axes: np.ndarray,
    out: np.ndarray,
    at: np.ndarray,
) -> int:
    """The reference loop of :meth:`ContactMonitor.update` (elliptic cones) as a kernel.

    Args:
        efc_force: ``data.efc_force``, ``(nefc,)``.
        contact: ``data.contact``'s ``geom (ncon, 2), frame (ncon, 9), pos (ncon,
            3), dim (ncon,), efc_address (ncon,)``.
        xipos: ``data.xipos``, ``(nbody, 3)``; the object's row is its CoM.
        geom_pose: ``data.geom_xpos (ngeom, 3), data.geom_xmat (ngeom, 9)``.
        table: the monitor's int64 table (:data:`LAYOUT`).
        axes: the monitor's pad frames (:data:`LAYOUT`).
        out: the output vector (:data:`LAYOUT`), overwritten.
        at: where each field of ``table`` and ``out`` starts.

    Returns:
        Flags: bit 0 object on the environment, bit 1 parties collide, bit 2
        object on the shelf, bit ``3 + i`` party ``i`` touches the object.
    """
    geom, frame, pos, dim, efc_address = contact
    geom_xpos, geom_xmat = geom_pose
    for j in range(out.shape[0]):
        out[j] = 0.0
    ow, pn, pt, pf = at[_WRENCH], at[_PAD_N], at[_PAD_T], at[_PAD_F]
    pww, pw, pax = at[_PAD_WW], at[_PAD_W], at[_AXES]
    oo, op, opg = at[_OWNER], at[_PAD], at[_PAD_GEOM]
    n_pad = table[at[_N_PADS]]
    nefc = efc_force.shape[0]
    body = table[at[_BODY]]
    cx, cy, cz = xipos[body, 0], xipos[body, 1], xipos[body, 2]
    flags = 0
    for i in range(geom.shape[0]):
        g1, g2 = geom[i, 0], geom[i, 1]
        o1 = table[oo + g1] if g1 >= 0 else ENVIRONMENT
        o2 = table[oo + g2] if g2 >= 0 else ENVIRONMENT
        k1 = table[op + g1] if g1 >= 0 else -1
        k2 = table[op + g2] if g2 >= 0 else -1
        if o1 >= 0 and o2 >= 0 and o1 != o2:
            flags |= 2
        on_object = (o1 == OBJECT) != (o2 == OBJECT)
        other = o2 if o1 == OBJECT else o1  # the side that is not the object
        if on_object and other == ENVIRONMENT:
            flags |= 1
        if on_object and other == SHELF:
            flags |= 4
        held = on_object and other >= 0
        if not held and k1 < 0 and k2 < 0:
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
        tx = ft1 * t10 + ft2 * t20  # tangential force on geom2, world
        ty = ft1 * t11 + ft2 * t21
        tz = ft1 * t12 + ft2 * t22
        gx = fn * n0 + tx  # force on geom2, world
        gy = fn * n1 + ty
        gz = fn * n2 + tz
        mx = m0 * n0 + m1 * t10 + m2 * t20  # torque on geom2, world
        my = m0 * n1 + m1 * t11 + m2 * t21
        mz = m0 * n2 + m1 * t12 + m2 * t22
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        if held:
            sg = 1.0 if o2 == OBJECT else -1.0  # -> the party's force on the object
            fx = sg * gx
            fy = sg * gy
            fz = sg * gz
            rx, ry, rz = px - cx, py - cy, pz - cz
            w = ow + 6 * other
            out[w] += fx
            out[w + 1] += fy
            out[w + 2] += fz
            out[w + 3] += ry * fz - rz * fy + sg * mx
            out[w + 4] += rz * fx - rx * fz + sg * my
            out[w + 5] += rx * fy - ry * fx + sg * mz
            flags |= 8 << other
        for side in range(2):
            k = k1 if side == 0 else k2
            if k < 0:
                continue
            # The force on geom1 is the opposite of the one on geom2; the pad
            # exerts the contact force on the other geom (sp).
            sf = -1.0 if side == 0 else 1.0
            sp = -sf
            out[pn + k] += abs(fn)
            out[pf + 3 * k] += sf * tx
            out[pf + 3 * k + 1] += sf * ty
            out[pf + 3 * k + 2] += sf * tz
            g = table[opg + k]
            rx = px - geom_xpos[g, 0]
            ry = py - geom_xpos[g, 1]
            rz = pz - geom_xpos[g, 2]
            fx = sp * gx
            fy = sp * gy
            fz = sp * gz
            w = pww + 6 * k
            out[w] += fx
            out[w + 1] += fy
            out[w + 2] += fz
            out[w + 3] += ry * fz - rz * fy + sp * mx
            out[w + 4] += rz * fx - rx * fz + sp * my
            out[w + 5] += rx * fy - ry * fx + sp * mz
    for k in range(n_pad):
        a, b, c = out[pf + 3 * k], out[pf + 3 * k + 1], out[pf + 3 * k + 2]
        out[pt + k] = math.sqrt(a * a + b * b + c * c)
        w = pww + 6 * k
        fx, fy, fz = out[w], out[w + 1], out[w + 2]
        mx, my, mz = out[w + 3], out[w + 4], out[w + 5]
        if fx == 0.0 and fy == 0.0 and fz == 0.0 and mx == 0.0 and my == 0.0 and mz == 0.0:
            continue  # no contact on this pad: its wrench stays zero
        g = table[opg + k]
        for j in range(3):  # the pad's axis j in the world: R_world_geom @ axis_geom
            lx, ly, lz = (
                axes[pax + 9 * k + 3 * j],
                axes[pax + 9 * k + 3 * j + 1],
                axes[pax + 9 * k + 3 * j + 2],
            )
            ux = geom_xmat[g, 0] * lx + geom_xmat[g, 1] * ly + geom_xmat[g, 2] * lz
            uy = geom_xmat[g, 3] * lx + geom_xmat[g, 4] * ly + geom_xmat[g, 5] * lz
            uz = geom_xmat[g, 6] * lx + geom_xmat[g, 7] * ly + geom_xmat[g, 8] * lz
            out[pw + 6 * k + j] = fx * ux + fy * uy + fz * uz
            out[pw + 6 * k + 3 + j] = mx * ux + my * uy + mz * uz
    return flags


_classify_ready = False


def _warm_up_classify() -> None:
    """Compile (or load) the kernel once per process, then freeze its types.

    One specialisation, with ``data.contact``'s fields typed "any layout":
    several contacts give strided views (rows of the ``mjContact`` struct
    array), one contact contiguous ones, which convert. Another type raises
    ``TypeError`` at the call and the monitor runs the reference.
    """
    global _classify_ready
    if _classify_ready:
        return
    at = LAYOUT.offsets(geoms=3, parties=2, pads=1)
    table = np.zeros(LAYOUT.size("table", geoms=3, pads=1), dtype=np.int64)
    axes = np.zeros(LAYOUT.size("axes", pads=1))
    out = np.zeros(LAYOUT.size("out", parties=2, pads=1))
    geom_pose = (np.zeros((3, 3)), np.zeros((3, 9)))
    rows = 4  # two contacts, every other row: strided views
    geom = np.tile(np.array([[1, 2, 0, 0]], dtype=np.int32), (rows, 1))[::2, :2]
    frame = np.tile(np.eye(3).ravel(), (rows, 2))[::2, :9]
    pos = np.zeros((rows, 4))[::2, :3]
    dim = np.full(rows, 4, dtype=np.int32)[::2]
    adr = np.zeros(rows, dtype=np.int32)[::2]
    fields = (geom, frame, pos, dim, adr)
    _classify(np.ones(8), fields, np.zeros((3, 3)), geom_pose, table, axes, out, at)
    if hasattr(_classify, "disable_compile"):  # a numba dispatcher
        _classify.disable_compile()
    _classify_ready = True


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
        parties: geoms of each party, any number, names unique.
        compiled: use the numba kernel (``None``: :data:`handoverkit.jit.ENABLED`);
            ``False`` runs the reference loop. Pyramidal cones, and more than
            :data:`MAX_COMPILED_PARTIES` parties, always run the reference.
        shelf_geoms: geoms of a shelf the object may stand on: a contact with
            them sets ``object_on_shelf``, not ``object_on_environment``
            (they belong to no party; pads touching them read the force).

    Raises:
        ConfigError: two parties with one name, a geom in two parties, a pad
            listed twice, a geom id the model does not have, a shelf geom
            that is a party's or the object's, or malformed ``pad_axes``.
        NotAvailableError: ``compiled=True`` without numba.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        object_body: int,
        parties: Iterable[PartyGeoms],
        *,
        compiled: bool | None = None,
        shelf_geoms: Iterable[int] = (),
    ) -> None:
        self.model = model
        self.object_body = int(object_body)
        self.parties = tuple(parties)
        self.shelf_geoms = frozenset(int(g) for g in shelf_geoms)
        self._names = tuple(p.name for p in self.parties)
        self._object_geoms = subtree_geoms(model, self.object_body)
        n = model.ngeom
        # owner[g]: index of the party owning geom g, ENVIRONMENT, OBJECT or SHELF;
        # pad[g]: the pad slot of geom g (parties' pads one after another), -1 if none.
        self._owner = np.full(n, ENVIRONMENT, dtype=np.int64)
        self._pad = np.full(n, -1, dtype=np.int64)
        self._pad_slices: list[slice] = []
        self._check_and_fill()
        self._pad_geom = np.array([g for p in self.parties for g in p.pads], dtype=np.int64)
        self._axes = (
            np.concatenate([p.axes() for p in self.parties]) if self.parties else np.zeros((0, 9))
        )
        self._pad_geom_list = self._pad_geom.tolist()
        self._axes_list = self._axes.tolist()
        self._owner_list = self._owner.tolist()
        self._pad_list = self._pad.tolist()
        self._n_pad = sum(len(p.pads) for p in self.parties)
        self._elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._f6 = np.zeros(6)
        self._compiled = (
            jit.use_compiled(compiled)
            and self._elliptic
            and len(self.parties) <= MAX_COMPILED_PARTIES
        )
        if self._compiled:
            _warm_up_classify()
            self._init_buffers()

    def _check_and_fill(self) -> None:
        """The owner and pad tables, and the :class:`ConfigError` of a malformed description."""
        where = "ContactMonitor"
        n = self.model.ngeom
        if len(set(self._names)) != len(self._names):
            raise ConfigError(f"{where}: party names must be unique, got {self._names}")
        slot = 0
        for i, p in enumerate(self.parties):
            for g in (*p.geoms, *p.pads):
                if not 0 <= int(g) < n:
                    raise ConfigError(
                        f"{where}: party {p.name!r} lists geom {g}, the model has 0..{n - 1}"
                    )
            for g in p.geoms:
                if self._owner[g] != ENVIRONMENT:
                    other = self._names[self._owner[g]]
                    raise ConfigError(
                        f"{where}: geom {g} is in parties {other!r} and {p.name!r}; "
                        "each geom belongs to at most one party"
                    )
                self._owner[g] = i
            for g in p.pads:
                if self._pad[g] >= 0:
                    raise ConfigError(f"{where}: pad geom {g} is listed twice")
                self._pad[g] = slot
                slot += 1
            self._pad_slices.append(slice(slot - len(p.pads), slot))
        self._owner[list(self._object_geoms)] = OBJECT
        for g in sorted(self.shelf_geoms):
            if not 0 <= g < n:
                raise ConfigError(f"{where}: shelf geom {g}: the model has geoms 0..{n - 1}")
            if self._owner[g] != ENVIRONMENT:
                what = (
                    "the object" if self._owner[g] == OBJECT else repr(self._names[self._owner[g]])
                )
                raise ConfigError(f"{where}: shelf geom {g} is also {what}'s")
            self._owner[g] = SHELF

    def _init_buffers(self) -> None:
        """The kernel's table and output vector, and the state it updates in place."""
        n_par = len(self.parties)
        sizes = {"geoms": self.model.ngeom, "parties": n_par, "pads": self._n_pad}
        self._at = LAYOUT.offsets(**sizes)
        self._table = np.zeros(LAYOUT.size("table", **sizes), dtype=np.int64)
        t = LAYOUT.views("table", self._table, self._at, **sizes)
        t["object_body"][...] = self.object_body
        t["n_pads"][...] = self._n_pad
        t["owner"][:] = self._owner
        t["pad"][:] = self._pad
        t["pad_geom"][:] = self._pad_geom
        self._axes_vec = np.zeros(LAYOUT.size("axes", **sizes))
        LAYOUT.views("axes", self._axes_vec, self._at, **sizes)["pad_axes"][:] = self._axes
        self._out = np.zeros(LAYOUT.size("out", **sizes))
        v = LAYOUT.views("out", self._out, self._at, **sizes)
        self._state = ContactState(
            wrench_on_object={n: v["wrench"][i] for i, n in enumerate(self._names)},
            touching=dict.fromkeys(self._names, False),
            pad_normal_N={
                n: v["pad_normal"][s] for n, s in zip(self._names, self._pad_slices, strict=True)
            },
            pad_tangential_N={
                n: v["pad_tangential"][s]
                for n, s in zip(self._names, self._pad_slices, strict=True)
            },
            pad_wrench={
                n: v["pad_wrench"][s] for n, s in zip(self._names, self._pad_slices, strict=True)
            },
            pad_force_world_N={
                n: v["pad_wrench_world"][s, :3]
                for n, s in zip(self._names, self._pad_slices, strict=True)
            },
            object_on_environment=False,
            parties_collide=False,
            object_on_shelf=False,
        )
        self._flags = 0
        self._touch_bits = tuple((n, 8 << i) for i, n in enumerate(self._names))
        self._data: mujoco.MjData | None = None  # the last data the kernel accepted
        self._xipos = np.zeros((0, 3))  # its xipos (a view that never moves)
        self._geom_pose = (np.zeros((0, 3)), np.zeros((0, 9)))  # its geom_xpos, geom_xmat
        # data.contact's fields for the kernel, valid while data.ncon == self._ncon
        self._contact: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
        self._contact = None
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
            self._xipos = xipos
            self._geom_pose = (data.geom_xpos, data.geom_xmat)
            self._contact, self._ncon = None, -1
        return ok

    def _views(
        self, data: mujoco.MjData, ncon: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``data.contact``'s fields for ``ncon`` contacts, the kernel's ``contact`` tuple.

        MuJoCo keeps the contacts at the start of the data's arena
        (``mj_clearEfc``: ``d->contact = d->arena``), so the views of their
        fields stay valid while the number of contacts does not change; they
        are fetched again when it does. Should a new view ever start elsewhere
        than the last one, the views are fetched on every call from then on.
        """
        con = data.contact
        geom = con.geom
        if self._contact is not None:  # the last views (of at least one contact)
            last = self._contact[0].__array_interface__["data"][0]
            if geom.__array_interface__["data"][0] != last:
                self._views_move = True
        self._contact = (geom, con.frame, con.pos, con.dim, con.efc_address)
        self._ncon = -1 if self._views_move else ncon
        return self._contact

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
            contact = self._contact
            if ncon != self._ncon or contact is None:
                contact = self._views(data, ncon)
            try:
                flags = _classify(
                    data.efc_force,
                    contact,
                    self._xipos,
                    self._geom_pose,
                    self._table,
                    self._axes_vec,
                    self._out,
                    self._at,
                )
            except TypeError:  # fields of a type the kernel was not compiled for
                return self._update_reference(data)
        else:
            self._out.fill(0.0)
            flags = 0
        if flags != self._flags:
            self._flags = flags
            st = self._state
            st.object_on_environment = bool(flags & 1)
            st.parties_collide = bool(flags & 2)
            st.object_on_shelf = bool(flags & 4)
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
        pad_n = [0.0] * self._n_pad
        pad_f = [[0.0, 0.0, 0.0] for _ in range(self._n_pad)]  # tangential force on each pad
        pad_ww = [[0.0] * 6 for _ in range(self._n_pad)]  # wrench each pad exerts, world
        on_env = False
        on_shelf = False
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
            pad_geom = self._pad_geom_list
            gxpos = data.geom_xpos  # pad centres, read per pad contact
            for i in range(ncon):
                g1, g2 = geoms[i]
                o1 = owner[g1] if g1 >= 0 else ENVIRONMENT  # -1: a flex
                o2 = owner[g2] if g2 >= 0 else ENVIRONMENT
                k1 = pad_of[g1] if g1 >= 0 else -1
                k2 = pad_of[g2] if g2 >= 0 else -1
                if o1 >= 0 and o2 >= 0 and o1 != o2:
                    collide = True
                on_object = (o1 == OBJECT) != (o2 == OBJECT)
                other = o2 if o1 == OBJECT else o1  # the side that is not the object
                if on_object and other == ENVIRONMENT:
                    on_env = True
                if on_object and other == SHELF:
                    on_shelf = True
                held = on_object and other >= 0
                if not held and k1 < 0 and k2 < 0:
                    continue  # no force needed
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
                fn, ft1, ft2, m0, m1, m2 = f
                # The force on geom2, in the world frame (frame rows: normal, tangent1, tangent2).
                tx = ft1 * t10 + ft2 * t20
                ty = ft1 * t11 + ft2 * t21
                tz = ft1 * t12 + ft2 * t22
                gx = fn * n0 + tx
                gy = fn * n1 + ty
                gz = fn * n2 + tz
                mx = m0 * n0 + m1 * t10 + m2 * t20  # and the torque on geom2
                my = m0 * n1 + m1 * t11 + m2 * t21
                mz = m0 * n2 + m1 * t12 + m2 * t22
                px, py, pz = poss[i]
                if held:
                    sg = 1.0 if o2 == OBJECT else -1.0  # -> the party's force on the object
                    fx = sg * gx
                    fy = sg * gy
                    fz = sg * gz
                    rx, ry, rz = px - cx, py - cy, pz - cz
                    w = wrench[other]
                    w[0] += fx
                    w[1] += fy
                    w[2] += fz
                    w[3] += ry * fz - rz * fy + sg * mx
                    w[4] += rz * fx - rx * fz + sg * my
                    w[5] += rx * fy - ry * fx + sg * mz
                    touching[other] = True
                for k, sp in ((k1, 1.0), (k2, -1.0)):  # the pad's force: +F as geom1
                    if k < 0:
                        continue
                    pad_n[k] += abs(fn)
                    pk = pad_f[k]  # the tangential force *on* the pad: -sp t
                    if sp > 0.0:
                        pk[0] -= tx
                        pk[1] -= ty
                        pk[2] -= tz
                    else:
                        pk[0] += tx
                        pk[1] += ty
                        pk[2] += tz
                    c0, c1, c2 = gxpos[pad_geom[k]].tolist()
                    rx, ry, rz = px - c0, py - c1, pz - c2
                    fx = sp * gx
                    fy = sp * gy
                    fz = sp * gz
                    w = pad_ww[k]
                    w[0] += fx
                    w[1] += fy
                    w[2] += fz
                    w[3] += ry * fz - rz * fy + sp * mx
                    w[4] += rz * fx - rx * fz + sp * my
                    w[5] += rx * fy - ry * fx + sp * mz
        pad_t = [math.sqrt(a * a + b * b + c * c) for a, b, c in pad_f]
        pad_w = self._pad_frame_wrench(data, pad_ww)
        names, slices = self._names, self._pad_slices
        return ContactState(
            wrench_on_object={n: np.array(wrench[i]) for i, n in enumerate(names)},
            touching={n: touching[i] for i, n in enumerate(names)},
            pad_normal_N={n: np.array(pad_n[s]) for n, s in zip(names, slices, strict=True)},
            pad_tangential_N={n: np.array(pad_t[s]) for n, s in zip(names, slices, strict=True)},
            pad_wrench={
                n: np.array(pad_w[s]).reshape(-1, 6) for n, s in zip(names, slices, strict=True)
            },
            pad_force_world_N={
                n: np.array(pad_ww[s], dtype=float).reshape(-1, 6)[:, :3]
                for n, s in zip(names, slices, strict=True)
            },
            object_on_environment=on_env,
            parties_collide=collide,
            object_on_shelf=on_shelf,
        )

    def _pad_frame_wrench(
        self, data: mujoco.MjData, pad_ww: list[list[float]]
    ) -> list[list[float]]:
        """Each pad's world wrench ``pad_ww`` (about its centre) in the pad's frame."""
        out = []
        xmat = data.geom_xmat
        for k, w in enumerate(pad_ww):
            fx, fy, fz, mx, my, mz = w
            row = [0.0] * 6
            out.append(row)
            if fx == 0.0 and fy == 0.0 and fz == 0.0 and mx == 0.0 and my == 0.0 and mz == 0.0:
                continue  # no contact on this pad: its wrench stays zero
            R = xmat[self._pad_geom_list[k]].tolist()
            ax = self._axes_list[k]
            for j in range(3):  # the pad's axis j in the world: R_world_geom @ axis_geom
                lx, ly, lz = ax[3 * j], ax[3 * j + 1], ax[3 * j + 2]
                ux = R[0] * lx + R[1] * ly + R[2] * lz
                uy = R[3] * lx + R[4] * ly + R[5] * lz
                uz = R[6] * lx + R[7] * ly + R[8] * lz
                row[j] = fx * ux + fy * uy + fz * uz
                row[3 + j] = mx * ux + my * uy + mz * uz
        return out


def facing_pad_axes(
    model: mujoco.MjModel, data: mujoco.MjData, pads: tuple[int, ...]
) -> tuple[tuple[float, ...], ...]:
    """Pad frames (:attr:`PartyGeoms.pad_axes`) of a hand whose pads face each other.

    Each pad's inward normal ``n`` is the pad geom's local axis (+-x, y or z)
    nearest to the direction from its centre to the mean centre of the other
    pads (a parallel jaw: toward the opposite finger); ``t1`` is the first of
    the geom's local x, y axes orthogonal to ``n``; ``t2 = n x t1``. For a
    Panda pad (thickness along the hand's closing axis y), ``n`` is the
    closing direction, ``t1`` the hand's x and ``t2`` +-z (approach for the
    left pad, its opposite for the right). Fewer than two pads: the geom frames.

    Args:
        model: compiled model.
        data: its data after ``mj_forward`` (the pads' poses).
        pads: the pad geom ids.

    Returns:
        One 9-tuple of rows ``(n, t1, t2)`` in the geom's frame per pad.
    """
    if len(pads) < 2:
        return tuple(tuple(np.eye(3).ravel().tolist()) for _ in pads)
    centres = np.array([data.geom_xpos[g] for g in pads])
    out = []
    for i, g in enumerate(pads):
        to_others = np.delete(centres, i, axis=0).mean(axis=0) - centres[i]
        local = data.geom_xmat[g].reshape(3, 3).T @ to_others
        a = int(np.argmax(np.abs(local)))
        n = np.zeros(3)
        n[a] = math.copysign(1.0, float(local[a]))
        t1 = np.eye(3)[1 if a == 0 else 0]
        t2 = np.cross(n, t1)
        out.append(tuple(np.concatenate((n, t1, t2)).tolist()))
    return tuple(out)
