"""Objects that are handed over: mass, inertia, geometry, friction and grasp points.

Every object is an :class:`ObjectSpec`; :data:`OBJECTS` is the registry of the
objects named by the seed papers, :func:`load_objects_toml` reads user objects,
and :func:`handoverkit.sim.objects.add_object` puts one into a MuJoCo ``MjSpec`` as a **free body**
(a free joint, never a weld: DESIGN.md, "Simulation rules"), with the exact
mass and inertia of the spec and geoms that carry its friction.

Object frame (the scene convention of :mod:`handoverkit.scenario`): ``z`` up
along the object's long axis (objects stand upright), ``x`` the approach axis
of the hands (the robot comes from ``-x``, the human from ``+x``), ``y`` the
closing axis of both hands. The **giver holds the upper part** and the
**receiver the lower part**: ``grasp_offset_giver`` / ``grasp_offset_receiver``
are points on the object's axis, far enough apart along ``z`` that two hands'
pads (a few cm tall) fit on the same object without touching. Upright objects
are symmetric under a half turn about ``z``, so the same placement works for
robot-to-human and human-to-robot.

Geometry and sizes (``size_m``, full lengths, not MuJoCo's half sizes):

=============  ==============================  ===================================
``geometry``   ``size_m``                      long axis
=============  ==============================  ===================================
``cylinder``   ``(radius, length)``            ``axis`` (default ``"z"``)
``capsule``    ``(radius, length)``, tip to    ``axis``; ``length >= 2 radius``
               tip (caps included)
``box``        ``(lx, ly, lz)`` edge lengths   (along the object axes)
=============  ==============================  ===================================

An object is one primary part (``geometry``, ``size_m``, ``axis``, centred at
the object origin) plus optional :class:`ObjectPart` s (a hammer's head). The
grasp points are on the primary part; :attr:`ObjectSpec.grip_width_m` is its
extent along ``y``, the opening a hand needs.

Mass properties: ``mass_kg`` is exact. ``p_obj_com`` and ``inertia_com``
(about the CoM, object frame) may be given; otherwise they are derived from
the parts as uniform solids, the mass split by volume unless a part names its
own ``mass_kg``. Invalid mass or inertia raises :class:`PhysicsError`.

Friction ``(sliding, torsional, rolling)`` uses MuJoCo's units (torsional and
rolling coefficients are lengths, m). MuJoCo combines two geoms' friction by
taking the larger; :func:`~handoverkit.sim.objects.add_object` gives the
object's geoms ``priority=1`` by default so that *the object's* coefficients
are those of every contact it makes (with pads, the floor, a table): the
friction of a user object then really changes how hard it is to hold.
``condim`` is 4 (sliding and torsional friction, the default) or 6 (plus
rolling).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np

from handoverkit.errors import (
    ConfigError,
    FileFormatError,
    MissingFileError,
    PhysicsError,
)
from handoverkit.mechanics import RigidObject

__all__ = [
    "GEOMETRIES",
    "OBJECTS",
    "ObjectPart",
    "ObjectSpec",
    "get_object",
    "load_objects_toml",
    "object_from_dict",
    "objects_from_tables",
]

GEOMETRIES = ("cylinder", "box", "capsule")
"""Primitive shapes an object part can have."""

_AXES = ("x", "y", "z")
_DEFAULT_FRICTION = (0.7, 0.005, 0.0001)


# --------------------------------------------------------------------------- validation


def _float(value: object, where: str, err: type[ConfigError] = ConfigError) -> float:
    if isinstance(value, bool):
        raise err(f"{where}: expected a number, got {value!r}")
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise err(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(out):
        raise err(f"{where}: expected a finite number, got {value!r}")
    return out


def _vec3(value: object, where: str) -> tuple[float, float, float]:
    if not isinstance(value, list | tuple | np.ndarray) or len(value) != 3:
        raise ConfigError(f"{where}: expected 3 numbers (m), got {value!r}")
    x, y, z = (_float(v, f"{where}[{i}]") for i, v in enumerate(value))
    return (x, y, z)


def _check_shape(geometry: object, size: object, axis: object, where: str) -> tuple:
    """Validate a part's shape; return ``(geometry, size tuple, axis)``."""
    if geometry not in GEOMETRIES:
        raise ConfigError(f"{where}.geometry: expected one of {list(GEOMETRIES)}, got {geometry!r}")
    if axis not in _AXES:
        raise ConfigError(f"{where}.axis: expected one of {list(_AXES)}, got {axis!r}")
    n = 3 if geometry == "box" else 2
    if not isinstance(size, list | tuple | np.ndarray) or len(size) != n:
        what = "(lx, ly, lz)" if n == 3 else "(radius, length)"
        raise ConfigError(f"{where}.size_m: expected {n} lengths {what} in m, got {size!r}")
    sz = tuple(_float(v, f"{where}.size_m[{i}]") for i, v in enumerate(size))
    if not all(v > 0.0 for v in sz):
        raise ConfigError(f"{where}.size_m: expected lengths > 0 m, got {sz!r}")
    if geometry == "capsule" and sz[1] < 2.0 * sz[0]:
        raise ConfigError(
            f"{where}.size_m: a capsule's tip-to-tip length must be >= 2 * radius "
            f"({2.0 * sz[0]:g} m), got {sz[1]:g} m"
        )
    return geometry, sz, axis


# --------------------------------------------------------------------------- parts


@dataclass(frozen=True)
class ObjectPart:
    """An extra primitive of an object (e.g. a hammer's head).

    Attributes:
        geometry: ``"cylinder"``, ``"box"`` or ``"capsule"``.
        size_m: full sizes, m (see the module docstring table).
        p_obj_part: centre of the part in the object frame, ``(3,)``, m.
        axis: long axis of a cylinder or capsule in the object frame.
        mass_kg: the part's share of the object's mass, kg, used only to derive
            the CoM and inertia; ``None`` splits what the named parts leave by
            volume.
    """

    geometry: str
    size_m: tuple[float, ...]
    p_obj_part: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, object frame
    axis: str = "z"
    mass_kg: float | None = None  # kg

    def __post_init__(self) -> None:
        where = "ObjectPart"
        _, size, _ = _check_shape(self.geometry, self.size_m, self.axis, where)
        object.__setattr__(self, "size_m", size)
        object.__setattr__(self, "p_obj_part", _vec3(self.p_obj_part, f"{where}.p_obj_part"))
        if self.mass_kg is not None:
            m = _float(self.mass_kg, f"{where}.mass_kg", PhysicsError)
            if m <= 0.0:
                raise PhysicsError(f"{where}.mass_kg: expected > 0 kg, got {m!r}")
            object.__setattr__(self, "mass_kg", m)

    @property
    def volume_m3(self) -> float:
        """Volume of the primitive, m^3."""
        return _volume(self.geometry, self.size_m)

    def inertia_about_centre(self, mass_kg: float) -> np.ndarray:
        """Inertia of the part as a uniform solid about its centre, object axes, ``(3, 3)``."""
        return _solid_inertia(self.geometry, self.size_m, self.axis, mass_kg)


def _volume(geometry: str, size: tuple[float, ...]) -> float:
    if geometry == "box":
        return size[0] * size[1] * size[2]
    r, length = size
    if geometry == "cylinder":
        return math.pi * r * r * length
    return math.pi * r * r * (length - 2.0 * r) + 4.0 / 3.0 * math.pi * r**3


def _solid_inertia(geometry: str, size: tuple[float, ...], axis: str, m: float) -> np.ndarray:
    """Uniform-solid inertia about the part's centre in object axes, kg m^2."""
    if geometry == "box":
        lx, ly, lz = size
        return np.diag(
            [m * (ly**2 + lz**2) / 12.0, m * (lx**2 + lz**2) / 12.0, m * (lx**2 + ly**2) / 12.0]
        )
    r, length = size
    if geometry == "cylinder":
        i_axial = 0.5 * m * r * r
        i_perp = m * (3.0 * r * r + length * length) / 12.0
    else:  # capsule: a cylinder of length h plus two hemispheres
        h = length - 2.0 * r
        v_cyl = math.pi * r * r * h
        v_sph = 4.0 / 3.0 * math.pi * r**3
        m_cyl = m * v_cyl / (v_cyl + v_sph)
        m_sph = m - m_cyl
        i_axial = 0.5 * m_cyl * r * r + 0.4 * m_sph * r * r
        i_perp = m_cyl * (3.0 * r * r + h * h) / 12.0 + m_sph * (
            0.4 * r * r + 0.25 * h * h + 0.375 * h * r
        )
    k = _AXES.index(axis)
    d = [i_perp, i_perp, i_perp]
    d[k] = i_axial
    return np.diag(d)


# --------------------------------------------------------------------------- the spec


@dataclass(frozen=True)
class ObjectSpec:
    """A graspable object (see the module docstring for frames and sizes).

    Defaults are those of the plastic water bottle of seed 000 (VI-2).

    Attributes:
        name: registry name.
        mass_kg: mass, kg, > 0.
        geometry: shape of the primary part: ``"cylinder"``, ``"box"``, ``"capsule"``.
        size_m: full sizes of the primary part, m.
        axis: long axis of a primary cylinder/capsule in the object frame.
        friction: MuJoCo ``(sliding, torsional m, rolling m)`` coefficients, >= 0
            (sliding > 0).
        condim: contact dimensionality, 4 or 6.
        p_obj_com: CoM in the object frame, ``(3,)``, m; ``None`` derives it.
        inertia_com: inertia about the CoM in object axes, 3x3 nested tuples,
            kg m^2; ``None`` derives it from the parts as uniform solids.
        grasp_offset_giver: where the giver holds it, object frame, ``(3,)``, m.
        grasp_offset_receiver: where the receiver holds it, object frame, m.
        parts: extra primitives (a hammer's head), see :class:`ObjectPart`.
        primary_mass_kg: the primary part's mass share when deriving the
            inertia, kg; ``None`` splits by volume.
        description: one line with the source of the numbers.

    After construction ``p_obj_com`` and ``inertia_com`` always hold numbers
    (derived ones filled in).

    Raises:
        PhysicsError: non-positive or non-finite mass, or an inertia that is not
            symmetric positive definite with the triangle inequality.
        ConfigError: any other bad field (shape, size, friction, condim...).
    """

    name: str = "bottle"
    mass_kg: float = 0.556  # kg
    geometry: str = "cylinder"
    size_m: tuple[float, ...] = (0.035, 0.22)  # m
    axis: str = "z"
    friction: tuple[float, float, float] = _DEFAULT_FRICTION  # (-, m, m)
    condim: int = 4
    p_obj_com: tuple[float, float, float] | None = None  # m, object frame
    inertia_com: tuple[tuple[float, float, float], ...] | None = None  # kg m^2, about CoM
    grasp_offset_giver: tuple[float, float, float] = (0.0, 0.0, 0.05)  # m, object frame
    grasp_offset_receiver: tuple[float, float, float] = (0.0, 0.0, -0.05)  # m, object frame
    parts: tuple[ObjectPart, ...] = ()
    primary_mass_kg: float | None = None  # kg
    description: str = ""

    def __post_init__(self) -> None:
        where = f"ObjectSpec({self.name!r})"
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"ObjectSpec.name: expected a non-empty string, got {self.name!r}")
        mass = _float(self.mass_kg, f"{where}.mass_kg", PhysicsError)
        if mass <= 0.0:
            raise PhysicsError(f"{where}.mass_kg: expected > 0 kg, got {mass!r}")
        object.__setattr__(self, "mass_kg", mass)
        _, size, _ = _check_shape(self.geometry, self.size_m, self.axis, where)
        object.__setattr__(self, "size_m", size)
        fr_in = self.friction
        if not isinstance(fr_in, list | tuple | np.ndarray) or len(fr_in) != 3:
            raise ConfigError(
                f"{where}.friction: expected (sliding, torsional, rolling), got {fr_in!r}"
            )
        fr = tuple(_float(v, f"{where}.friction[{i}]") for i, v in enumerate(fr_in))
        if fr[0] <= 0.0 or fr[1] < 0.0 or fr[2] < 0.0:
            raise ConfigError(f"{where}.friction: expected sliding > 0 and others >= 0, got {fr!r}")
        object.__setattr__(self, "friction", fr)
        if self.condim not in (4, 6) or isinstance(self.condim, bool):
            raise ConfigError(f"{where}.condim: expected 4 or 6, got {self.condim!r}")
        for name in ("grasp_offset_giver", "grasp_offset_receiver"):
            object.__setattr__(self, name, _vec3(getattr(self, name), f"{where}.{name}"))
        parts = tuple(self.parts)
        if not all(isinstance(p, ObjectPart) for p in parts):
            raise ConfigError(f"{where}.parts: expected ObjectPart entries, got {parts!r}")
        object.__setattr__(self, "parts", parts)
        if self.primary_mass_kg is not None:
            pm = _float(self.primary_mass_kg, f"{where}.primary_mass_kg", PhysicsError)
            if pm <= 0.0:
                raise PhysicsError(f"{where}.primary_mass_kg: expected > 0 kg, got {pm!r}")
            object.__setattr__(self, "primary_mass_kg", pm)
        masses = self._part_masses(where)
        com: tuple[float, ...]
        if self.p_obj_com is None:
            moment = cast(  # a sum over at least one part: an array
                np.ndarray,
                sum(
                    m * np.asarray(p.p_obj_part)
                    for m, p in zip(masses, self.all_parts, strict=True)
                ),
            )
            com = tuple(float(v) for v in moment / mass)
        else:
            com = _vec3(self.p_obj_com, f"{where}.p_obj_com")
        object.__setattr__(self, "p_obj_com", com)
        if self.inertia_com is None:
            J = np.zeros((3, 3))
            for m, p in zip(masses, self.all_parts, strict=True):
                d = np.asarray(p.p_obj_part) - np.asarray(com)
                J += p.inertia_about_centre(m) + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
        else:
            J = cast(np.ndarray, self.inertia_com)  # as given: RigidObject validates it
        try:
            rigid = RigidObject(mass_kg=mass, inertia_com=J, p_obj_com=np.asarray(com))
        except PhysicsError as exc:
            raise PhysicsError(f"{where}: {exc}") from None
        object.__setattr__(
            self, "inertia_com", tuple(tuple(float(v) for v in row) for row in rigid.inertia_com)
        )

    # -- derived -------------------------------------------------------

    @property
    def primary(self) -> ObjectPart:
        """The primary part (centred at the object origin)."""
        return ObjectPart(
            self.geometry, self.size_m, (0.0, 0.0, 0.0), self.axis, self.primary_mass_kg
        )

    @property
    def all_parts(self) -> tuple[ObjectPart, ...]:
        """Primary part first, then :attr:`parts`."""
        return (self.primary, *self.parts)

    def _part_masses(self, where: str) -> list[float]:
        parts = self.all_parts
        named = sum(p.mass_kg for p in parts if p.mass_kg is not None)
        free = [p for p in parts if p.mass_kg is None]
        rest = self.mass_kg - named
        if rest < -1e-12 or (free and rest <= 0.0):
            raise PhysicsError(
                f"{where}: part masses sum to {named:g} kg, which leaves {rest:g} kg of "
                f"mass_kg = {self.mass_kg:g} kg for {len(free)} part(s) without a mass"
            )
        if not free and abs(rest) > 1e-9 * self.mass_kg:
            raise PhysicsError(
                f"{where}: part masses sum to {named:g} kg, expected mass_kg = {self.mass_kg:g} kg"
            )
        v_free = sum(p.volume_m3 for p in free)
        return [p.mass_kg if p.mass_kg is not None else rest * p.volume_m3 / v_free for p in parts]

    def scaled(self, *, mass: float = 1.0, friction: float = 1.0) -> ObjectSpec:
        """This object ``mass`` times heavier and ``friction`` times as slippery-or-not.

        Every mass (the object's, its parts' and its inertia) is multiplied by
        ``mass``, the sliding friction by ``friction``; shape, centre of mass
        and grasp points stay. The simulation of a robustness check uses the
        scaled object while the parties keep this one's numbers
        (``ScenarioConfig.object_mass_scale``).

        Raises:
            ConfigError: a factor that is not a finite number > 0.
        """
        for name, v in (("mass", mass), ("friction", friction)):
            if isinstance(v, bool) or not (
                isinstance(v, int | float) and math.isfinite(v) and v > 0
            ):
                raise ConfigError(f"ObjectSpec.scaled: {name} must be a number > 0, got {v!r}")
        if mass == 1.0 and friction == 1.0:
            return self
        f = self.friction
        return replace(
            self,
            mass_kg=self.mass_kg * mass,
            primary_mass_kg=None if self.primary_mass_kg is None else self.primary_mass_kg * mass,
            parts=tuple(
                p if p.mass_kg is None else replace(p, mass_kg=p.mass_kg * mass) for p in self.parts
            ),
            inertia_com=tuple(tuple(v * mass for v in row) for row in self.inertia),
            friction=(f[0] * friction, f[1], f[2]),
        )

    @property
    def inertia(self) -> np.ndarray:
        """Inertia about the CoM in object axes, ``(3, 3)``, kg m^2 (a copy)."""
        return np.array(self.inertia_com, dtype=float)

    @property
    def com(self) -> np.ndarray:
        """CoM in the object frame, ``(3,)``, m (a copy)."""
        return np.array(self.p_obj_com, dtype=float)

    @property
    def weight_N(self) -> float:
        """Weight ``m g`` with g = 9.81 m/s^2, N."""
        return 9.81 * self.mass_kg

    @property
    def grip_width_m(self) -> float:
        """Extent of the primary part along the closing axis ``y``, m."""
        if self.geometry == "box":
            return self.size_m[1]
        if self.axis == "y":
            return self.size_m[1]
        return 2.0 * self.size_m[0]

    def half_extent_m(self, direction_obj: object) -> float:
        """Extent of the primary part from its centre along a direction (object frame), m.

        The support function of the box or cylinder: how far a hand closing on
        the primary part reaches in along ``direction_obj`` (for instance the
        approach axis), so a controller can keep its palm off a deep object.
        """
        d = np.asarray(direction_obj, dtype=float)
        d = d / float(np.linalg.norm(d))
        if self.geometry == "box":
            return float(0.5 * np.sum(np.abs(d) * np.asarray(self.size_m)))
        radius, length = self.size_m[0], self.size_m[1]
        k = "xyz".index(self.axis)
        along = abs(float(d[k]))
        if self.geometry == "capsule":  # a sphere-swept segment
            return (0.5 * length - radius) * along + radius
        across = math.sqrt(max(0.0, 1.0 - along * along))
        return radius * across + 0.5 * length * along

    def grasp_standoff_m(self, approach_obj: object, palm_clearance_m: float) -> float:
        """How far short of a grasp point a hand's TCP stops along its approach axis, m.

        Zero when the object fits between the pads and the palm (its
        :meth:`half_extent_m` along the approach is at most the hand's
        ``palm_clearance_m``); otherwise the excess plus 5 mm, so the palm
        stays off a deep object and the pads still close on it.
        """
        return max(0.0, self.half_extent_m(approach_obj) - float(palm_clearance_m) + 0.005)

    def grasp_offset(self, giver: bool) -> np.ndarray:
        """The giver's (``giver=True``) or the receiver's grasp point, object frame, m."""
        return np.array(self.grasp_offset_giver if giver else self.grasp_offset_receiver)

    def rigid(self) -> RigidObject:
        """The mass properties as a :class:`~handoverkit.mechanics.RigidObject`."""
        return RigidObject(mass_kg=self.mass_kg, inertia_com=self.inertia, p_obj_com=self.com)


# --------------------------------------------------------------------------- registry


def _thin_cylinder_shell(
    m: float, r: float, length: float
) -> tuple[tuple[float, float, float], ...]:
    """Inertia of a thin-walled closed cylinder (wall and both end caps by area), axis z."""
    a_wall = 2.0 * math.pi * r * length
    a_cap = math.pi * r * r
    m_wall = m * a_wall / (a_wall + 2.0 * a_cap)
    m_cap = 0.5 * (m - m_wall)
    i_z = m_wall * r * r + 2.0 * (0.5 * m_cap * r * r)
    i_x = m_wall * (0.5 * r * r + length * length / 12.0) + 2.0 * m_cap * (
        0.25 * r * r + 0.25 * length * length
    )
    return ((i_x, 0.0, 0.0), (0.0, i_x, 0.0), (0.0, 0.0, i_z))


OBJECTS: dict[str, ObjectSpec] = {
    "bottle": ObjectSpec(
        name="bottle",
        mass_kg=0.556,
        geometry="cylinder",
        size_m=(0.035, 0.22),
        friction=(0.7, 0.005, 0.0001),
        grasp_offset_giver=(0.0, 0.0, 0.05),
        grasp_offset_receiver=(0.0, 0.0, -0.05),
        description=(
            "plastic water bottle of seed 000 VI-2, m_o = 0.556 kg; 0.07 m diameter, "
            "0.22 m tall (a full 0.5 L bottle, modelled as a uniform solid)"
        ),
    ),
    "handle": ObjectSpec(
        name="handle",
        mass_kg=0.56,
        geometry="box",
        size_m=(0.035, 0.035, 0.30),
        friction=(0.8, 0.005, 0.0001),
        grasp_offset_giver=(0.0, 0.0, 0.09),
        grasp_offset_receiver=(0.0, 0.0, -0.09),
        description=(
            "instrumented object of seed 000 IV: two 0.28 kg handles joined by an ATI "
            "Nano25, m_o = 0.56 kg. Modelled as one 0.30 m bar of uniform density with the "
            "grasp points at the centres of the two handles (+-0.09 m). The bar stands "
            "upright (seed 000 had it held both horizontally and vertically): with the "
            "hands approaching along x, a bar along x would run into their palms"
        ),
    ),
    "hammer": ObjectSpec(
        name="hammer",
        mass_kg=0.3,
        geometry="capsule",
        size_m=(0.014, 0.30),
        primary_mass_kg=0.12,
        parts=(ObjectPart("box", (0.10, 0.026, 0.028), (0.0, 0.0, 0.162), mass_kg=0.18),),
        friction=(0.7, 0.005, 0.0001),
        grasp_offset_giver=(0.0, 0.0, 0.09),
        grasp_offset_receiver=(0.0, 0.0, -0.06),
        description=(
            "engineer's hammer of seed 001 (4.2), 0.3 kg; the seed gives only the mass: "
            "a 0.30 m wooden handle (0.12 kg) with a 0.18 kg steel head on top, so the "
            "CoM sits 0.097 m above the handle centre; presented head up, the giver "
            "holding near the head, the receiver the lower handle"
        ),
    ),
    "bottle-full": ObjectSpec(
        name="bottle-full",
        mass_kg=0.306,
        geometry="cylinder",
        size_m=(0.0325, 0.20),
        friction=(0.7, 0.005, 0.0001),
        grasp_offset_giver=(0.0, 0.0, 0.045),
        grasp_offset_receiver=(0.0, 0.0, -0.045),
        description=(
            "full plastic bottle of seed 004 IV: the sensed weight is 3 N (Fig. 8), so "
            "m = 3 / 9.81 = 0.306 kg; size not given, 0.065 m x 0.20 m chosen (a 0.33 L bottle)"
        ),
    ),
    "bottle-empty": ObjectSpec(
        name="bottle-empty",
        mass_kg=0.03,
        geometry="cylinder",
        size_m=(0.0325, 0.20),
        friction=(0.7, 0.005, 0.0001),
        inertia_com=_thin_cylinder_shell(0.03, 0.0325, 0.20),
        grasp_offset_giver=(0.0, 0.0, 0.045),
        grasp_offset_receiver=(0.0, 0.0, -0.045),
        description=(
            "empty plastic bottle of seed 004 IV (grip as low as 1 N); mass not given: "
            "0.03 kg chosen (a PET bottle's shell), same size as bottle-full, thin-shell inertia"
        ),
    ),
    "box-small": ObjectSpec(
        name="box-small",
        mass_kg=0.15,
        geometry="box",
        size_m=(0.06, 0.05, 0.12),
        friction=(0.6, 0.005, 0.0001),
        grasp_offset_giver=(0.0, 0.0, 0.03),
        grasp_offset_receiver=(0.0, 0.0, -0.03),
        description=(
            "small cardboard box of seed 004 IV; the seed gives no size or mass: "
            "0.06 x 0.05 x 0.12 m and 0.15 kg chosen (a filled carton)"
        ),
    ),
    "box-large": ObjectSpec(
        name="box-large",
        mass_kg=0.40,
        geometry="box",
        size_m=(0.12, 0.07, 0.20),
        friction=(0.6, 0.005, 0.0001),
        grasp_offset_giver=(0.0, 0.0, 0.05),
        grasp_offset_receiver=(0.0, 0.0, -0.05),
        description=(
            "large cardboard box of seed 004 IV; the seed gives no size or mass: "
            "0.12 x 0.07 x 0.20 m and 0.40 kg chosen, 0.07 m across the grip so a "
            "Franka Hand (0.08 m stroke) still closes on it"
        ),
    ),
}
"""The objects of the seed papers, by name (see each entry's ``description``)."""


def get_object(name: str, extra: dict[str, ObjectSpec] | None = None) -> ObjectSpec:
    """The object called ``name`` from :data:`OBJECTS` (or from ``extra`` first).

    Raises:
        ConfigError: unknown name; the message lists the valid names.
    """
    table = {**OBJECTS, **(extra or {})}
    try:
        return table[name]
    except (KeyError, TypeError):
        raise ConfigError(f"object: unknown {name!r}; valid objects are {sorted(table)}") from None


# --------------------------------------------------------------------------- user objects

_KEYS = (
    "mass_kg",
    "geometry",
    "size_m",
    "axis",
    "friction",
    "condim",
    "p_obj_com",
    "inertia_com",
    "grasp_offset_giver",
    "grasp_offset_receiver",
    "parts",
    "primary_mass_kg",
    "description",
    "name",
)
_PART_KEYS = ("geometry", "size_m", "p_obj_part", "axis", "mass_kg")


def object_from_dict(
    d: dict[str, Any], *, name: str | None = None, where: str = "object"
) -> ObjectSpec:
    """Build an :class:`ObjectSpec` from a plain dict (one ``[object.NAME]`` TOML table).

    Keys are the field names of :class:`ObjectSpec`; ``inertia_com`` is a 3x3
    nested array; ``parts`` an array of tables with the keys of
    :class:`ObjectPart` (``geometry``, ``size_m``, ``p_obj_part``, ``axis``,
    ``mass_kg``). ``mass_kg``, ``geometry`` and ``size_m`` are required.

    Args:
        d: the table.
        name: the object's name (default ``d["name"]``).
        where: key path for error messages (e.g. ``"objects.toml: object.mug"``).

    Raises:
        ConfigError: unknown or missing key, or a bad value; the message starts
            with the key path. :class:`PhysicsError` for bad mass or inertia.
    """
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a table of object fields, got {d!r}")
    unknown = sorted(set(d) - set(_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys are {sorted(_KEYS)}")
    for key in ("mass_kg", "geometry", "size_m"):
        if key not in d:
            raise ConfigError(f"{where}: missing required key {key!r}")
    kwargs = {k: v for k, v in d.items() if k != "parts"}
    kwargs["name"] = name if name is not None else d.get("name", "object")
    for key in ("size_m", "friction", "p_obj_com", "grasp_offset_giver", "grasp_offset_receiver"):
        if isinstance(kwargs.get(key), list):
            kwargs[key] = tuple(kwargs[key])
    if "inertia_com" in kwargs:
        J = kwargs["inertia_com"]
        if not (
            isinstance(J, list | tuple)
            and len(J) == 3
            and all(isinstance(row, list | tuple) and len(row) == 3 for row in J)
        ):
            raise PhysicsError(
                f"{where}.inertia_com: expected a 3x3 array (kg m^2) like "
                f"[[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]], got {J!r}"
            )
        kwargs["inertia_com"] = tuple(tuple(row) for row in J)
    parts = []
    raw_parts = d.get("parts", [])
    if not isinstance(raw_parts, list):
        raise ConfigError(f"{where}.parts: expected an array of tables, got {raw_parts!r}")
    for i, p in enumerate(raw_parts):
        pw = f"{where}.parts[{i}]"
        if not isinstance(p, dict):
            raise ConfigError(f"{pw}: expected a table, got {p!r}")
        bad = sorted(set(p) - set(_PART_KEYS))
        if bad:
            raise ConfigError(f"{pw}: unknown key(s) {bad}; valid keys are {sorted(_PART_KEYS)}")
        for key in ("geometry", "size_m"):
            if key not in p:
                raise ConfigError(f"{pw}: missing required key {key!r}")
        pk = dict(p)
        for key in ("size_m", "p_obj_part"):
            if isinstance(pk.get(key), list):
                pk[key] = tuple(pk[key])
        try:
            parts.append(ObjectPart(**pk))
        except ConfigError as exc:
            raise type(exc)(f"{pw}: {exc}") from None
    kwargs["parts"] = tuple(parts)
    try:
        return ObjectSpec(**kwargs)
    except ConfigError as exc:
        raise type(exc)(f"{where}: {exc}") from None


def objects_from_tables(tables: dict[str, Any], where: str = "objects") -> dict[str, ObjectSpec]:
    """``{NAME: table}`` (e.g. ``ScenarioConfig.objects``) to ``{NAME: ObjectSpec}``."""
    if not isinstance(tables, dict):
        raise ConfigError(f"{where}: expected a table of object tables, got {tables!r}")
    return {
        str(n): object_from_dict(t, name=str(n), where=f"{where}.{n}") for n, t in tables.items()
    }


def load_objects_toml(path: str | Path) -> dict[str, ObjectSpec]:
    """User objects from a TOML file of ``[object.NAME]`` tables (``[objects.NAME]`` works too).

    Example::

        [object.mug]
        mass_kg = 0.35
        geometry = "cylinder"
        size_m = [0.04, 0.10]
        friction = [0.6, 0.005, 0.0001]
        grasp_offset_giver = [0.0, 0.0, 0.025]
        grasp_offset_receiver = [0.0, 0.0, -0.025]

    Raises:
        MissingFileError: no such file.
        FileFormatError: not valid TOML, or no ``object`` table.
        ConfigError: a bad entry; the message names the file and key path.
    """
    import tomllib

    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"objects file {str(path)!r} does not exist")
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(f"objects file {str(path)!r} is not valid TOML: {exc}") from None
    keys = [k for k in ("object", "objects") if k in doc]
    if not keys:
        raise FileFormatError(
            f"objects file {str(path)!r}: expected [object.NAME] tables, found top-level "
            f"keys {sorted(doc)}"
        )
    out: dict[str, ObjectSpec] = {}
    for key in keys:
        out.update(objects_from_tables(doc[key], where=f"{path.name}: {key}"))
    return out
