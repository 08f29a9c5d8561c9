"""Online load share and internal wrench from a raw wrist F/T stream (seed 000 IV-A, VI-2).

The robot's only direct view of a handover is the 6-axis force/torque sensor
at its wrist. This estimator turns that stream (1 kHz) into the quantities of
seed 000's wrench decomposition for the robot's own hand: the load share
``alpha`` (eq. 7), the motion shares (eq. 6) and the internal wrench ``u_int``
(eq. 2), with the other party unknown.

F/T convention (what :class:`~handoverkit.party.Observation` delivers and the
simulator produces): ``wrench_ft`` is the raw reading ``[f; tau]`` in the
*sensor* frame, equal to the wrench the tool side (hand and whatever it holds)
exerts on the arm side at the sensor origin, plus a constant sensor bias and
noise; ``q_world_ft`` is the sensor frame's orientation. At rest, holding an
object of mass ``m`` in a hand of mass ``m_h``, ``R f_sensor = (m_h + m) g +
R b_f`` with ``g = GRAVITY`` and ``R = R_world_ft``.

From the reading, Newton-Euler on the hand (the part below the sensor) gives
the wrench the hand applies *on the object*, about the grasp point, in the
world frame::

    f_ho   = m_h (g - a) - R (f_s - b_f)
    tau_ho = R [ m_h p_hc x R^T (g - a) - p_gr x R^T f_ho - (tau_s - b_tau) ]

with ``p_hc`` and ``p_gr`` the hand's CoM and the grasp point in the sensor
frame and ``a`` the hand's linear acceleration (zero unless given). The hand's
own rotational inertia is neglected. The object's CoM is assumed at the grasp
point (a power grasp around it, seed 000 VI-2), so ``u_ho = [f_ho; tau_ho]``
is the party's wrench ``u_i`` about the CoM that
:func:`~handoverkit.mechanics.split_wrench` splits.

Calibration (seed 000 VI-2: "a calibration step with the robot in a static
configuration to compute the baseline forces/torques from the object; this
accounts for the mass of the hand and object"): with the hand static and the
object held alone (or the hand empty), the reading must equal the weight of
the hand and the object, so the *sensor bias* is the mean difference between
the readings and that model. Because the bias is identified in the sensor
frame and the weights are modelled in the world frame, the wrist may turn
after calibration without changing the estimate (a naive tare, subtracting
the static reading, would not survive a rotation). The same period gives the
noise level per axis, used by the outlier gate.

Smoothing: a first-order low-pass with time constant ``time_constant_s``
(default 15 ms, a cut-off near 10 Hz) filters the hand's wrench (and the
motion wrench when an acceleration is given) *before* the split, so the clamp
of eq. 7 does not bias the average near 0 or 1. Why 15 ms: the passing phase
lasts 300-500 ms (seed 000 II-A), so the load share moves at up to ~5 /s (a
minimum-jerk ramp of 0.4 s); 15 ms lags it by about 0.07 at the steepest
point and by a constant 15 ms in time, while it cuts white noise of 0.05 N
(alpha noise 0.009 per sample for a 0.556 kg object) about fivefold at 1 kHz.
Shorter trades noise for lag; the threshold baseline's alpha = 0.2 switch
(seed 000 VI-3) is reached 15 ms late.

Bad samples never raise inside the loop: a missing (``None``), wrongly shaped
or non-finite reading or quaternion, a non-unit quaternion, a stamp that does
not advance, or a reading that jumps more than ``outlier_sigma`` calibration
sigmas (times sqrt 2) from the last accepted one is rejected (the gate is
skipped after a gap longer than ``max_stale_s``, where no jump can be judged).
The estimator then returns its last good estimate with ``valid=False``, a
flag naming the reason, and the time since the last good sample in
``stale_s``; :attr:`LoadShareEstimator.n_rejected` counts them. A jump that
persists for ``outlier_max_consecutive`` samples is a real change (the object
was dropped or grabbed) and is accepted (flag ``"step"``): the gate delays a
true step by that many samples and never touches a handover ramp (0.025 N per
sample against a 0.7 N gate). Calling :meth:`~LoadShareEstimator.update`
before a calibration is a programming error and raises
:class:`~handoverkit.errors.HandoverError`.

Speed (:mod:`handoverkit.jit`): a sample's checks after its shapes and an
accepted sample's algebra (the outlier gate, the inverse model, the
low-pass, the object's motion wrench when an acceleration is given, and the
split of eq. 2, 6, 7) run as one numba kernel, :func:`_update_kernel`. It
takes the sample's three arrays as they come and the estimator's state and
parameters packed in two vectors described by one layout, :data:`LAYOUT`.
An update then costs about 3 us with or without an acceleration, against
about 20 us (45 us with one) for the numpy code
(``benchmarks/bench_load_share.py``). The numpy code is the reference
(``compiled=False``) that the kernel is tested against. The shape checks, the
streaming calibration and the flags are the same Python code on both paths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError, HandoverError, InputError, PhysicsError, SensorError
from handoverkit.mechanics import (
    GRAVITY,
    MOTION_EPS,
    RigidObject,
    gravity_wrench,
    motion_wrench,
    split_wrench,
)
from handoverkit.spatial import matrix_from_quat, skew

__all__ = [
    "FLAGS",
    "LoadShareEstimate",
    "LoadShareEstimator",
    "LoadShareParams",
    "hand_wrench_from_ft",
]

FLAGS: dict[str, str] = {
    "missing": "no reading (None) this tick",
    "shape": "reading, quaternion or acceleration with the wrong shape or type",
    "nonfinite": "NaN or inf in the reading, quaternion or acceleration",
    "quat": "quaternion far from unit norm (|q|^2 off by more than 1e-3)",
    "time": "stamp not finite or not after the last accepted one",
    "outlier": "reading jumped more than outlier_sigma calibration sigmas",
    "step": "an outlier run long enough to be real; accepted",
    "stale": "no good reading for longer than max_stale_s",
    "calibrating": "inside a streaming calibration; no estimate yet",
    "recalibrating": "the calibration window was not static; started again",
}
"""Every flag :class:`LoadShareEstimate` can carry (joined with ``|``), with its meaning."""

_ARENA_ROWS = 1024  # estimates per block of the compiled path's result arrays
_QUAT_TOL = 1e-3  # accepted | |q|^2 - 1 |; such quaternions are renormalised
_GATE_FLOOR = (0.01, 0.01, 0.01, 0.0005, 0.0005, 0.0005)  # N, N m: least sigma the gate uses


def _finite_number(cls: str, name: str, value: object, lo: float, strict: bool) -> float:
    if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
        v = float(value)
        if v > lo if strict else v >= lo:
            return v
    op = ">" if strict else ">="
    err = PhysicsError if name.endswith("_kg") else ConfigError
    raise err(f"{cls}.{name}: expected a finite number {op} {lo:g}, got {value!r}")


def _vec3_field(cls: str, name: str, value: object) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(
            f"{cls}.{name}: expected 3 finite numbers (m, sensor frame), got {value!r}"
        )
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class LoadShareParams:
    """Parameters of the wrist F/T load-share estimator (seed 000 IV-A, VI-2).

    Defaults: the 0.556 kg plastic bottle of seed 000 VI-2, an Allegro-sized
    hand (about 1 kg below the sensor), a 15 ms low-pass (see the module
    docstring for why) and a 0.5 s static calibration.
    """

    object_mass_kg: float = 0.556  # kg, seed 000 VI-2 (only the mass enters alpha, eq. 7)
    hand_mass_kg: float = 1.0  # kg, everything below the sensor except the object
    p_ft_hand_com: tuple[float, float, float] = (0.0, 0.0, 0.05)  # m, hand CoM, sensor frame
    p_ft_grasp: tuple[float, float, float] = (0.0, 0.0, 0.12)  # m, grasp point = object CoM
    object_inertia_kgm2: tuple[float, float, float] | None = None  # kg m^2, principal, sensor axes
    time_constant_s: float = 0.015  # s, first-order low-pass; 0 disables smoothing
    calibration_duration_s: float = 0.5  # s, streaming calibration length
    calibration_min_samples: int = 50  # samples a calibration needs at least
    calibration_max_std_N: float = 0.5  # N, larger force spread = the hand was not static
    max_stale_s: float = 0.01  # s, no good sample for longer than this adds "stale"
    outlier_sigma: float = 10.0  # calibration sigmas per sample that count as a jump; 0 = off
    outlier_max_consecutive: int = 5  # a jump lasting this many samples is accepted as real

    def __post_init__(self) -> None:
        cls = "LoadShareParams"
        _finite_number(cls, "object_mass_kg", self.object_mass_kg, 0.0, strict=True)
        _finite_number(cls, "hand_mass_kg", self.hand_mass_kg, 0.0, strict=False)
        for name in ("p_ft_hand_com", "p_ft_grasp"):
            object.__setattr__(self, name, _vec3_field(cls, name, getattr(self, name)))
        if self.object_inertia_kgm2 is not None:
            J = np.asarray(self.object_inertia_kgm2, dtype=float)
            if J.shape != (3,):
                raise PhysicsError(
                    f"{cls}.object_inertia_kgm2: expected 3 principal moments (kg m^2), "
                    f"got {self.object_inertia_kgm2!r}"
                )
            try:
                RigidObject(mass_kg=self.object_mass_kg, inertia_com=np.diag(J))
            except PhysicsError as exc:
                raise PhysicsError(f"{cls}.object_inertia_kgm2: {exc}") from None
            object.__setattr__(self, "object_inertia_kgm2", tuple(float(v) for v in J))
        _finite_number(cls, "time_constant_s", self.time_constant_s, 0.0, strict=False)
        _finite_number(cls, "calibration_duration_s", self.calibration_duration_s, 0.0, True)
        _finite_number(cls, "calibration_max_std_N", self.calibration_max_std_N, 0.0, True)
        _finite_number(cls, "max_stale_s", self.max_stale_s, 0.0, strict=True)
        _finite_number(cls, "outlier_sigma", self.outlier_sigma, 0.0, strict=False)
        for name, lo in (("calibration_min_samples", 2), ("outlier_max_consecutive", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ConfigError(f"{cls}.{name}: expected an integer >= {lo}, got {v!r}")

    def rigid_object(self) -> RigidObject:
        """The held object as a :class:`~handoverkit.mechanics.RigidObject` (frame = sensor axes).

        Without ``object_inertia_kgm2`` the inertia is that of a 5 cm radius of
        gyration, about a 0.5 l bottle; it matters only for ``beta_tau`` when
        an angular acceleration is given.
        """
        if self.object_inertia_kgm2 is None:
            J = self.object_mass_kg * 0.05**2 * np.eye(3)
        else:
            J = np.diag(self.object_inertia_kgm2)
        return RigidObject(mass_kg=self.object_mass_kg, inertia_com=J)


def hand_wrench_from_ft(
    wrench_ft: object,
    R_world_ft: object,
    params: LoadShareParams,
    bias_ft: object = (0.0,) * 6,
    accel_world: object | None = None,
) -> np.ndarray:
    """The wrench the hand applies on the object, from F/T readings (the inverse model).

    Implements the Newton-Euler relation of the module docstring, batched over
    leading dimensions; the estimator inlines the same algebra per sample.

    Args:
        wrench_ft: raw readings ``[f; tau]``, sensor frame, ``(..., 6)``, N and N m.
        R_world_ft: sensor orientations, ``(..., 3, 3)``.
        params: hand mass and geometry.
        bias_ft: sensor bias to remove, ``(6,)`` or ``(..., 6)``.
        accel_world: hand linear acceleration (first three entries used),
            ``(..., 3)`` or ``(..., 6)``, m/s^2; ``None`` is rest.

    Returns:
        ``[f; tau]`` on the object about the grasp point, world frame, ``(..., 6)``.

    Raises:
        InputError: wrong shapes.
    """
    w = np.asarray(wrench_ft, dtype=float) - np.asarray(bias_ft, dtype=float)
    R = np.asarray(R_world_ft, dtype=float)
    if w.shape[-1:] != (6,) or R.shape[-2:] != (3, 3):
        raise InputError(
            f"hand_wrench_from_ft: expected wrench_ft (..., 6) and R_world_ft (..., 3, 3), "
            f"got {w.shape} and {R.shape}"
        )
    g = np.broadcast_to(GRAVITY, (*w.shape[:-1], 3))
    if accel_world is not None:
        g = g - np.asarray(accel_world, dtype=float)[..., :3]
    Rt = np.swapaxes(R, -1, -2)
    g_s = np.einsum("...ij,...j->...i", Rt, g)
    m_h = params.hand_mass_kg
    f_s = m_h * g_s - w[..., :3]
    tau_s = (
        m_h * np.cross(np.asarray(params.p_ft_hand_com), g_s)
        - np.cross(np.asarray(params.p_ft_grasp), f_s)
        - w[..., 3:]
    )
    return np.concatenate(
        [np.einsum("...ij,...j->...i", R, f_s), np.einsum("...ij,...j->...i", R, tau_s)], axis=-1
    )


@dataclass(slots=True)
class LoadShareEstimate:
    """One tick's load-share estimate (treat as read-only; its arrays are).

    Not a frozen dataclass only because a frozen one costs 2.5 us more to
    build, a tenth of the estimator's budget per tick.

    Attributes:
        t_s: stamp of the update that produced this, s.
        alpha: smoothed load share of this party (eq. 7), in ``[0, 1]``.
        alpha_raw: single-sample load share, unfiltered and *unclamped* (it
            scatters around 1 at rest), for diagnostics.
        f_world_on_object: smoothed force this hand applies on the object,
            world frame, ``(3,)``, N (read-only).
        u_int: internal wrench estimate ``u_i - A_mot u_mot - alpha g_o`` about
            the grasp point / object CoM, world frame, ``(6,)`` (eq. 2; read-only).
        beta_f: this party's share of the object's motion force (eq. 6); 0
            without an acceleration input.
        valid: this tick's sample was used; False when it was rejected (the
            other fields then hold the last good estimate).
        stale_s: time since the last good sample, s (0 when valid; inf when
            the stamp itself is unusable).
        flags: ``|``-joined names from :data:`FLAGS`, ``""`` when all is well.
    """

    t_s: float
    alpha: float
    alpha_raw: float
    f_world_on_object: np.ndarray
    u_int: np.ndarray
    beta_f: float
    valid: bool
    stale_s: float
    flags: str


# --------------------------------------------------------------------------- the compiled kernel

LAYOUT = jit.Layout(
    # The filter's state between samples, one copy for the kernel and the reference;
    # then the kernel's scratch (it allocates nothing).
    state=(
        ("t_good", ()),  # s, stamp of the last accepted sample (-inf: none yet)
        ("have_w_last", ()),  # 1 when w_last holds a reading the gate may compare with
        ("run", ()),  # consecutive outliers so far
        ("moving", ()),  # 1 while a motion wrench is given or has not decayed
        ("xu", (6,)),  # filtered u_i, the hand's wrench on the object, world frame
        ("w_last", (6,)),  # last accepted raw reading (the gate compares with it)
        ("u", (6,)),  # unfiltered u_i of the last accepted sample
        ("xm", (6,)),  # filtered u_mot, the object's motion wrench, world frame
        ("u_mot", (6,)),  # unfiltered u_mot of the last accepted sample (0 without accel)
        ("R", (3, 3)),  # scratch: R_world_ft
        ("buf", (9,)),  # scratch: [R^T (g - a); w - bias]
        ("u_s", (6,)),  # scratch: K @ buf, the hand's wrench on the object, sensor frame
        ("jw", (6,)),  # scratch: R^T omega_dot, then J_com of it
    ),
    # Set at construction (the model) and by each calibration (the bias and the gate).
    params=(
        ("K", (6, 9)),  # inverse model: u_sensor_frame = K @ [R^T (g - a); w - bias]
        ("bias", (6,)),  # N, N m; sensor bias
        ("gate", (6,)),  # N, N m; the per-axis jump that is an outlier
        ("gate_on", ()),  # 1 when the outlier gate is on
        ("max_run", ()),  # outlier_max_consecutive
        ("tau", ()),  # s, time_constant_s
        ("max_stale", ()),  # s, max_stale_s
        ("gravity", (3,)),  # m/s^2, GRAVITY
        ("g_o", (6,)),  # N, the object's gravity wrench (a +z force)
        ("mass", ()),  # kg, the object's mass
        ("J_com", (3, 3)),  # kg m^2, its inertia about the CoM, sensor axes
    ),
)  # fmt: skip
"""The one layout of :func:`_update_kernel`'s packed ``state`` and ``params``."""

_AT = LAYOUT.offsets()
"""Where each field starts (no size symbols: one table for every estimator)."""
_OFFSET: dict[str, int] = dict(zip(LAYOUT.names, _AT.tolist(), strict=True))
"""The same offsets by name, as Python ints (the reference's scalar state)."""

# Positions in ``_AT`` of every field (compile-time constants in the kernel).
_T_GOOD, _HAVE_W_LAST, _RUN, _MOVING, _XU, _W_LAST, _U, _XM, _U_MOT = map(
    LAYOUT.index,
    ("t_good", "have_w_last", "run", "moving", "xu", "w_last", "u", "xm", "u_mot"),
)
_R, _BUF, _U_S, _JW = map(LAYOUT.index, ("R", "buf", "u_s", "jw"))
_K, _BIAS, _GATE, _GATE_ON, _MAX_RUN, _TAU, _MAX_STALE = map(
    LAYOUT.index, ("K", "bias", "gate", "gate_on", "max_run", "tau", "max_stale")
)
_GRAVITY, _G_O, _MASS, _J_COM = map(LAYOUT.index, ("gravity", "g_o", "mass", "J_com"))

_DECAYED = 1e-9  # N, N m: a filtered motion wrench below this on every axis has decayed

_KERNEL_FLAGS = ("", "outlier", "step", "nonfinite", "quat", "time")
"""The flag of each :func:`_update_kernel` code."""


@jit.njit
def _clamped_ratio(num: float, den: float) -> float:
    """The clamp of eq. 6-7 as :func:`handoverkit.mechanics.split_wrench` has it."""
    if den <= MOTION_EPS * MOTION_EPS:
        return 0.0
    r = num / den
    if r < 0.0:
        return 0.0
    if r > 1.0:
        return 1.0
    return r


@jit.njit
def _update_kernel(
    t: float,
    wrench_ft: np.ndarray,
    q_world_ft: np.ndarray,
    accel_hand: np.ndarray,
    state: np.ndarray,
    params: np.ndarray,
    at: np.ndarray,
    out: np.ndarray,
    row: int,
) -> tuple[int, float, float, float]:
    """One sample of :meth:`LoadShareEstimator.update` once its shapes are checked.

    The reference's checks in its order (a non-finite reading, quaternion or
    acceleration, a quaternion off unit norm, a stamp that does not advance,
    the outlier gate), then its algebra: the inverse model, the low-pass of
    the hand's wrench and of the object's motion wrench
    (:func:`~handoverkit.mechanics.motion_wrench` with ``omega = 0``:
    ``[m a; R J R^T omega_dot]``), and the split of eq. 2, 6, 7
    (:func:`~handoverkit.mechanics.split_wrench`, in its order of
    operations), inlined to eq. 7 alone when nothing moves.

    Args:
        t: this sample's stamp, s.
        wrench_ft: raw reading ``(6,)``.
        q_world_ft: sensor quaternion ``(4,)``.
        accel_hand: ``[a; omega_dot]`` ``(6,)``, or ``(0,)`` for none.
        state: the estimator's state and the kernel's scratch (:data:`LAYOUT`),
            updated in place when the sample is accepted (only ``run`` when it
            is an outlier).
        params: the estimator's parameters (:data:`LAYOUT`).
        at: where each field of ``state`` and ``params`` starts (:data:`_AT`).
        out, row: ``out[row]`` ``(9,)`` is written with ``u_int`` (``[:6]``)
            and the filtered force on the object (``[6:9]``).

    The three sample arrays are the caller's, C-contiguous, writable float64
    (one compiled type), passed as they are: copying their 16 numbers into a
    packed vector costs about 1 us in numpy, three more arguments 0.2 us.

    Returns:
        ``(code, alpha_raw, alpha, beta_f)``: ``code`` 0 for an accepted
        sample, 2 for a jump accepted as a step, and for a rejected one
        (nothing changed but ``run``) 1 outlier, 3 non-finite, 4 quaternion,
        5 time; the estimate's scalars (NaN when rejected).
    """
    nan = math.nan
    w, acc = wrench_ft, accel_hand
    moved = acc.shape[0] == 6
    qw, qx, qy, qz = q_world_ft[0], q_world_ft[1], q_world_ft[2], q_world_ft[3]
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    w_sq = 0.0
    for i in range(6):
        w_sq += w[i] * w[i]
    a_sq = 0.0
    if moved:
        for i in range(6):
            a_sq += acc[i] * acc[i]
    if not (math.isfinite(w_sq) and math.isfinite(n2) and math.isfinite(a_sq)):
        return 3, nan, nan, nan
    if abs(n2 - 1.0) > _QUAT_TOL:
        return 4, nan, nan, nan
    t_good = state[at[_T_GOOD]]
    if not (math.isfinite(t) and t > t_good):
        return 5, nan, nan, nan
    # ---- outlier gate: a jump against the last accepted raw reading
    o_wl, o_gate, o_run = at[_W_LAST], at[_GATE], at[_RUN]
    code = 0
    if (
        params[at[_GATE_ON]] > 0.0
        and state[at[_HAVE_W_LAST]] > 0.0
        and t - t_good <= params[at[_MAX_STALE]]
    ):
        for i in range(6):
            if abs(w[i] - state[o_wl + i]) > params[o_gate + i]:
                state[o_run] += 1.0
                if state[o_run] < params[at[_MAX_RUN]]:
                    return 1, nan, nan, nan
                code = 2
                break
    state[o_run] = 0.0
    state[at[_HAVE_W_LAST]] = 1.0
    for i in range(6):
        state[o_wl + i] = w[i]
    # ---- the hand's wrench on the object, world frame (module docstring)
    if n2 != 1.0:
        s = math.sqrt(n2)
        qw, qx, qy, qz = qw / s, qx / s, qy / s, qz / s
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    R = state[at[_R] : at[_R] + 9]  # spatial.matrix_from_quat, row-major
    R[0], R[1], R[2] = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    R[3], R[4], R[5] = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    R[6], R[7], R[8] = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    o_g, o_bias, o_K = at[_GRAVITY], at[_BIAS], at[_K]
    buf, u_s = state[at[_BUF] : at[_BUF] + 9], state[at[_U_S] : at[_U_S] + 6]
    ga0 = params[o_g] - acc[0] if moved else params[o_g]  # g - a
    ga1 = params[o_g + 1] - acc[1] if moved else params[o_g + 1]
    ga2 = params[o_g + 2] - acc[2] if moved else params[o_g + 2]
    for j in range(3):
        buf[j] = R[j] * ga0 + R[3 + j] * ga1 + R[6 + j] * ga2
    for j in range(6):
        buf[3 + j] = w[j] - params[o_bias + j]
    for i in range(6):
        s = 0.0
        for j in range(9):
            s += params[o_K + 9 * i + j] * buf[j]
        u_s[i] = s
    o_u, o_xu, o_xm, o_um = at[_U], at[_XU], at[_XM], at[_U_MOT]
    for h in range(0, 6, 3):
        for i in range(3):
            state[o_u + h + i] = (
                R[3 * i] * u_s[h] + R[3 * i + 1] * u_s[h + 1] + R[3 * i + 2] * u_s[h + 2]
            )
    # ---- low-pass, then split (eq. 2, 6, 7)
    tau = params[at[_TAU]]
    k = 1.0 if tau <= 0.0 else -math.expm1(-(t - t_good) / tau)
    state[at[_T_GOOD]] = t
    for i in range(6):
        state[o_xu + i] += k * (state[o_u + i] - state[o_xu + i])
    for i in range(3):
        out[row, 6 + i] = state[o_xu + i]
    o_go = at[_G_O]
    weight = params[o_go + 2]
    if not moved and state[at[_MOVING]] == 0.0:
        # Nothing moves: beta = 0, and g_o being a pure +z force, eq. 7 is f_z / |g_o|.
        a = state[o_xu + 2] / weight
        alpha = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
        for i in range(6):
            out[row, i] = state[o_xu + i]
        out[row, 2] -= alpha * weight
        return code, state[o_u + 2] / weight, alpha, 0.0
    if moved:  # this sample's motion wrench [m a; R J_com R^T omega_dot]
        o_J, jw = at[_J_COM], state[at[_JW] : at[_JW] + 6]
        for j in range(3):
            jw[j] = R[j] * acc[3] + R[3 + j] * acc[4] + R[6 + j] * acc[5]
        for i in range(3):
            jw[3 + i] = (
                params[o_J + 3 * i] * jw[0]
                + params[o_J + 3 * i + 1] * jw[1]
                + params[o_J + 3 * i + 2] * jw[2]
            )
        m = params[at[_MASS]]
        for i in range(3):
            state[o_um + i] = m * acc[i]
            state[o_um + 3 + i] = R[3 * i] * jw[3] + R[3 * i + 1] * jw[4] + R[3 * i + 2] * jw[5]
        for i in range(6):
            state[o_xm + i] += k * (state[o_um + i] - state[o_xm + i])
        state[at[_MOVING]] = 1.0
    else:
        still = True
        for i in range(6):
            state[o_um + i] = 0.0
            state[o_xm + i] -= k * state[o_xm + i]  # the motion wrench decays with the filter...
            if abs(state[o_xm + i]) > _DECAYED:
                still = False
        if still:  # ...until it is gone
            state[at[_MOVING]] = 0.0
    # split_wrench(xu, xm, g_o)
    f0, f1, f2 = state[o_xu], state[o_xu + 1], state[o_xu + 2]
    t0, t1, t2 = state[o_xu + 3], state[o_xu + 4], state[o_xu + 5]
    m0, m1, m2 = state[o_xm], state[o_xm + 1], state[o_xm + 2]
    n0, n1, n2 = state[o_xm + 3], state[o_xm + 4], state[o_xm + 5]
    g0, g1, g2 = params[o_go], params[o_go + 1], params[o_go + 2]
    beta_f = _clamped_ratio(f0 * m0 + f1 * m1 + f2 * m2, m0 * m0 + m1 * m1 + m2 * m2)
    beta_tau = _clamped_ratio(t0 * n0 + t1 * n1 + t2 * n2, n0 * n0 + n1 * n1 + n2 * n2)
    r0, r1, r2 = f0 - beta_f * m0, f1 - beta_f * m1, f2 - beta_f * m2
    alpha = _clamped_ratio(r0 * g0 + r1 * g1 + r2 * g2, g0 * g0 + g1 * g1 + g2 * g2)
    out[row, 0] = f0 - beta_f * m0 - alpha * g0
    out[row, 1] = f1 - beta_f * m1 - alpha * g1
    out[row, 2] = f2 - beta_f * m2 - alpha * g2
    out[row, 3] = t0 - beta_tau * n0
    out[row, 4] = t1 - beta_tau * n1
    out[row, 5] = t2 - beta_tau * n2
    # Unclamped single-sample alpha (g_o has only a z force).
    return code, (state[o_u + 2] - beta_f * state[o_um + 2]) / weight, alpha, beta_f


def _warm_up() -> None:
    """Compile or load the kernel (its one type), with an acceleration and without."""
    state, params = np.zeros(LAYOUT.size("state")), np.zeros(LAYOUT.size("params"))
    state[_OFFSET["t_good"]] = 0.0
    params[_OFFSET["tau"]], params[_OFFSET["max_stale"]] = 0.015, 0.01
    params[_OFFSET["g_o"] + 2], params[_OFFSET["mass"]] = 5.0, 0.5
    w, q, out = np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros((2, 9))
    _update_kernel(0.1, w, q, np.zeros(6), state, params, _AT, out, 0)
    _update_kernel(0.2, w, q, np.zeros(0), state, params, _AT, out, 1)


jit.on_warm_up(_warm_up)


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.flags.writeable = False
    return arr


class LoadShareEstimator:
    """Stateful wrist-F/T load-share estimator, fed once per control tick (1 kHz).

    Usage::

        est = LoadShareEstimator(LoadShareParams(object_mass_kg=0.556, hand_mass_kg=1.0))
        est.calibrate(static_readings, q_world_ft)        # or begin_calibration() + updates
        e = est.update(obs.t_s, obs.wrench_ft, obs.q_world_ft)
        if e.valid: grip = f(e.alpha)

    Args:
        params: estimator parameters.
        compiled: run an accepted sample's algebra as a numba kernel
            (``None``: :data:`handoverkit.jit.ENABLED`); ``False`` runs the
            numpy reference.
    """

    def __init__(
        self, params: LoadShareParams | None = None, *, compiled: bool | None = None
    ) -> None:
        self.params = params if params is not None else LoadShareParams()
        self.compiled = jit.use_compiled(compiled)
        p = self.params
        self._obj = p.rigid_object()
        self._g_o = gravity_wrench(self._obj)
        self._weight_N = float(self._g_o[2])  # |g| of eq. 7, > 0
        S_hc = skew(p.p_ft_hand_com)
        S_gr = skew(p.p_ft_grasp)
        # u_sensor_frame = K_g @ R^T (g - a) + K_w @ (wrench_ft - bias) = K @ [R^T (g - a); w - b]
        K_g = np.vstack([p.hand_mass_kg * np.eye(3), p.hand_mass_kg * (S_hc - S_gr)])
        K_w = np.block([[-np.eye(3), np.zeros((3, 3))], [S_gr, -np.eye(3)]])
        self._K = np.hstack([K_g, K_w])  # (6, 9)
        self._buf9 = np.zeros(9)
        self._zero6 = _readonly(np.zeros(6))
        self._no_accel = np.zeros(0)  # the kernel's "no acceleration"
        # The kernel's parameters (LAYOUT); each calibration writes the bias and the gate.
        self._kernel_params = np.zeros(LAYOUT.size("params"))
        pv = LAYOUT.views("params", self._kernel_params, _AT)
        pv["K"][...] = self._K
        pv["max_run"][...] = p.outlier_max_consecutive
        pv["tau"][...] = p.time_constant_s
        pv["max_stale"][...] = p.max_stale_s
        pv["gravity"][...] = GRAVITY
        pv["g_o"][...] = self._g_o
        pv["mass"][...] = self._obj.mass_kg
        pv["J_com"][...] = self._obj.inertia_com
        # The estimates' arrays are read-only views of rows of a block the kernel
        # writes, each row once (cheaper than a new array made read-only per tick).
        self._arena = np.empty((0, 9))
        self._arena_ro = self._arena
        self._row = _ARENA_ROWS
        self.n_updates = 0
        self.n_rejected = 0
        self.n_outliers = 0
        self.n_calibration_restarts = 0
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the calibration and the filter (the counters are kept)."""
        self._calibrated = False
        self._calibrating = False
        self.bias_ft: np.ndarray | None = None
        self.noise_std_ft: np.ndarray | None = None
        self._gate: list[float] | None = None
        # The filter's state (LAYOUT), one vector for the kernel and the reference.
        self._state = np.zeros(LAYOUT.size("state"))
        sv = LAYOUT.views("state", self._state, _AT)
        self._xu = sv["xu"]  # filtered u_i, the hand's wrench on the object, world frame
        self._w_last = sv["w_last"]  # last accepted raw reading (for the outlier gate)
        self._u = sv["u"]  # unfiltered u_i of the last accepted sample
        self._xm = sv["xm"]  # filtered u_mot, the object's motion wrench, world frame
        self._t_good = -math.inf
        self._last: LoadShareEstimate | None = None

    # The state vector's scalars, as the reference reads and writes them.

    @property
    def _t_good(self) -> float:
        """Stamp of the last accepted sample (or calibration reading), s; -inf before any."""
        return float(self._state[_OFFSET["t_good"]])

    @_t_good.setter
    def _t_good(self, t: float) -> None:
        self._state[_OFFSET["t_good"]] = t

    @property
    def _have_w_last(self) -> bool:
        """Whether the outlier gate has a last accepted reading to compare with."""
        return bool(self._state[_OFFSET["have_w_last"]])

    @_have_w_last.setter
    def _have_w_last(self, value: bool) -> None:
        self._state[_OFFSET["have_w_last"]] = float(value)

    @property
    def _run(self) -> int:
        """Consecutive outliers so far."""
        return int(self._state[_OFFSET["run"]])

    @_run.setter
    def _run(self, n: int) -> None:
        self._state[_OFFSET["run"]] = n

    @property
    def _moving(self) -> bool:
        """An acceleration was given and its motion wrench has not decayed."""
        return bool(self._state[_OFFSET["moving"]])

    @_moving.setter
    def _moving(self, value: bool) -> None:
        self._state[_OFFSET["moving"]] = float(value)

    @property
    def calibrated(self) -> bool:
        """True once a calibration has finished."""
        return self._calibrated

    @property
    def calibrating(self) -> bool:
        """True during a streaming calibration."""
        return self._calibrating

    # ------------------------------------------------------------ calibration

    def _reading_at_rest(self, R: np.ndarray, object_in_hand: bool) -> np.ndarray:
        """Model reading ``(n, 6)`` of a static hand (and object) at orientations ``(n, 3, 3)``."""
        p = self.params
        g_s = np.einsum("nji,j->ni", R, GRAVITY)  # R^T g, (n, 3)
        m_o = p.object_mass_kg if object_in_hand else 0.0
        f = (p.hand_mass_kg + m_o) * g_s
        tau = p.hand_mass_kg * np.cross(p.p_ft_hand_com, g_s) + m_o * np.cross(p.p_ft_grasp, g_s)
        return np.hstack([f, tau])

    def calibrate(
        self,
        wrench_ft: object,
        q_world_ft: object,
        object_in_hand: bool = True,
        t_end_s: float | None = None,
    ) -> np.ndarray:
        """Identify the sensor bias from readings of a static hand (seed 000 VI-2).

        The hand must be still (any number of orientations) and hold the
        object alone (``object_in_hand``) or be empty. The bias is the mean of
        ``reading - model``; its spread is the per-axis noise the outlier gate uses.
        The filter restarts at the calibrated state (``alpha`` = 1 or 0); give
        ``t_end_s`` so that the next update continues it from there (otherwise
        the first update starts the filter at its own, unfiltered, sample).

        Args:
            wrench_ft: raw readings, sensor frame, ``(n, 6)``, N and N m.
            q_world_ft: sensor orientation ``(w, x, y, z)``, ``(4,)`` or ``(n, 4)``.
            object_in_hand: whether the hand holds the object during calibration.
            t_end_s: stamp of the last calibration reading, s (optional); later
                updates must be newer.

        Returns:
            The identified bias, ``(6,)`` (also in :attr:`bias_ft`).

        Raises:
            InputError: wrong shapes, non-finite values or non-unit quaternions.
            SensorError: fewer than ``calibration_min_samples`` readings, or a
                force spread above ``calibration_max_std_N`` (not static).
        """
        w = np.asarray(wrench_ft, dtype=float)
        q = np.asarray(q_world_ft, dtype=float)
        if w.ndim != 2 or w.shape[1] != 6:
            raise InputError(
                f"LoadShareEstimator.calibrate: wrench_ft expected (n, 6), got {w.shape}"
            )
        if q.shape not in ((4,), (w.shape[0], 4)):
            raise InputError(
                f"LoadShareEstimator.calibrate: q_world_ft expected (4,) or ({w.shape[0]}, 4), "
                f"got {q.shape}"
            )
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(q))):
            raise InputError(
                "LoadShareEstimator.calibrate: readings and quaternions must be finite "
                "(drop bad samples before calibrating)"
            )
        try:  # one orientation: one model reading, broadcast (the same rows, 0.1 ms less)
            R = matrix_from_quat(q[None] if q.ndim == 1 else q)  # checks unit norm
        except InputError:
            R = matrix_from_quat(np.broadcast_to(q, (w.shape[0], 4)))  # raises for all rows
        residual = w - self._reading_at_rest(R, object_in_hand)
        if t_end_s is not None and not math.isfinite(t_end_s):
            raise InputError(
                f"LoadShareEstimator.calibrate: t_end_s must be finite, got {t_end_s!r}"
            )
        self._finish_calibration(
            residual.sum(axis=0), (residual**2).sum(axis=0), w.shape[0], object_in_hand, t_end_s
        )
        assert self.bias_ft is not None
        return self.bias_ft.copy()

    def begin_calibration(self, object_in_hand: bool = True) -> None:
        """Start a streaming calibration: the next updates are static readings.

        It ends by itself after ``calibration_duration_s`` of good samples (or
        at :meth:`end_calibration`); meanwhile :meth:`update` returns
        ``valid=False`` with the flag ``"calibrating"``. A window whose force
        spread shows the hand was not static is discarded and started again
        (flag ``"recalibrating"``), so nothing raises inside the loop.
        """
        self.reset()
        self._calibrating = True
        self._cal_in_hand = bool(object_in_hand)
        self._cal_restart()

    def _cal_restart(self) -> None:
        self._cal_sum = np.zeros(6)
        self._cal_sq = np.zeros(6)
        self._cal_n = 0
        self._cal_t0 = math.nan
        self._cal_t1 = -math.inf

    def end_calibration(self) -> np.ndarray:
        """Finish a streaming calibration now.

        Returns:
            The identified bias, ``(6,)``.

        Raises:
            HandoverError: no streaming calibration is running.
            SensorError: too few good samples, or the hand was not static.
        """
        if not self._calibrating:
            raise HandoverError(
                "LoadShareEstimator.end_calibration: no calibration running; "
                "call begin_calibration() first"
            )
        self._finish_calibration(
            self._cal_sum, self._cal_sq, self._cal_n, self._cal_in_hand, self._cal_t1
        )
        assert self.bias_ft is not None
        return self.bias_ft.copy()

    def _calibration_problem(self, s: np.ndarray, sq: np.ndarray, n: int) -> str:
        p = self.params
        if n < p.calibration_min_samples:
            return f"{n} good samples, expected at least {p.calibration_min_samples}"
        var = np.maximum(sq / n - (s / n) ** 2, 0.0)
        spread = float(np.sqrt(var[:3].max()))
        if spread > p.calibration_max_std_N:
            return (
                f"force spread {spread:.3g} N exceeds calibration_max_std_N = "
                f"{p.calibration_max_std_N} N: the hand was not static, or hand_mass_kg / "
                "object_mass_kg do not match the readings at the orientations used"
            )
        return ""

    def _finish_calibration(
        self, s: np.ndarray, sq: np.ndarray, n: int, in_hand: bool, t_last: float | None
    ) -> None:
        problem = self._calibration_problem(s, sq, n)
        if problem:
            raise SensorError(f"LoadShareEstimator calibration failed: {problem}")
        bias = s / n
        std = np.sqrt(np.maximum(sq / n - bias**2, 0.0) * n / max(n - 1, 1))
        self.bias_ft = _readonly(bias)
        self.noise_std_ft = _readonly(std)
        p = self.params
        self._gate = (
            (p.outlier_sigma * math.sqrt(2.0) * np.maximum(std, _GATE_FLOOR)).tolist()
            if p.outlier_sigma > 0
            else None
        )
        pv = LAYOUT.views("params", self._kernel_params, _AT)
        pv["bias"][...] = bias
        pv["gate"][...] = 0.0 if self._gate is None else self._gate
        pv["gate_on"][...] = self._gate is not None
        self._calibrated = True
        self._calibrating = False
        # Start the filter at the calibrated state: alone with the object, or empty.
        self._xu[:] = 0.0
        self._xm[:] = 0.0
        self._moving = False
        if in_hand:
            self._xu[:3] = self._g_o[:3]
        self._run = 0
        self._have_w_last = False
        self._t_good = -math.inf if t_last is None else t_last
        f = _readonly(self._xu[:3].copy())
        alpha0 = 1.0 if in_hand else 0.0
        t0 = math.nan if t_last is None else t_last
        self._last = LoadShareEstimate(t0, alpha0, alpha0, f, self._zero6, 0.0, True, 0.0, "")

    # ------------------------------------------------------------------ update

    def _hold(self, t: float, flags: str) -> LoadShareEstimate:
        """The last good estimate, marked invalid with ``flags``."""
        self.n_rejected += 1
        last = self._last
        assert last is not None
        stale = t - self._t_good if math.isfinite(t) else math.inf
        if stale > self.params.max_stale_s:
            flags += "|stale"
        return LoadShareEstimate(
            t, last.alpha, last.alpha_raw, last.f_world_on_object, last.u_int, last.beta_f,
            False, stale, flags,
        )  # fmt: skip

    def update(
        self,
        t_s: float,
        wrench_ft: object,
        q_world_ft: object,
        accel_hand: object | None = None,
    ) -> LoadShareEstimate:
        """Process one F/T sample; never raises on a bad sample (see the module docstring).

        Args:
            t_s: sample time, s (must increase).
            wrench_ft: raw reading ``[f; tau]``, sensor frame, ``(6,)``, N and N m,
                or ``None`` when no sample arrived.
            q_world_ft: sensor orientation ``(w, x, y, z)``, ``(4,)``.
            accel_hand: optional hand (and object) acceleration ``[a; omega_dot]``,
                world frame, ``(6,)``, m/s^2 and rad/s^2: removes the hand's
                inertial force and gives eq. 6 its motion wrench. Gyroscopic
                terms are neglected (``omega`` = 0: about 1e-3 N m for a bottle
                turning at 1 rad/s, below the sensor noise).

        Returns:
            The estimate for this tick.

        Raises:
            HandoverError: the estimator was never calibrated (and is not
                calibrating).
        """
        if not (self._calibrated or self._calibrating):
            raise HandoverError(
                "LoadShareEstimator.update: not calibrated; call calibrate(readings, q) or "
                "begin_calibration() with the hand static first (seed 000 VI-2)"
            )
        self.n_updates += 1
        try:
            t = float(t_s)
        except (TypeError, ValueError):
            t = math.nan
        # ---- validate the sample without raising
        if wrench_ft is None:
            return self._reject(t, "missing")
        try:
            w = np.asarray(wrench_ft, dtype=float)
            q = np.asarray(q_world_ft, dtype=float)
            acc = None if accel_hand is None else np.asarray(accel_hand, dtype=float)
        except (TypeError, ValueError):
            return self._reject(t, "shape")
        if w.shape != (6,) or q.shape != (4,) or (acc is not None and acc.shape != (6,)):
            return self._reject(t, "shape")
        if self.compiled and not self._calibrating:
            return self._update_compiled(t, w, q, acc)
        qw, qx, qy, qz = q.tolist()
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        w0, w1, w2, w3, w4, w5 = w.tolist()
        w2_sum = w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3 + w4 * w4 + w5 * w5
        if not (math.isfinite(w2_sum) and math.isfinite(n2)):
            return self._reject(t, "nonfinite")
        if acc is not None and not math.isfinite(sum(a * a for a in acc.tolist())):
            return self._reject(t, "nonfinite")  # Python floats: an overflow is inf, no warning
        if abs(n2 - 1.0) > _QUAT_TOL:
            return self._reject(t, "quat")
        t_good = self._t_good
        if not (math.isfinite(t) and t > t_good):
            return self._reject(t, "time")
        if n2 != 1.0:
            q = q / math.sqrt(n2)
        R = matrix_from_quat(q)
        if self._calibrating:
            return self._calibration_step(t, w, R)
        flags = ""
        # ---- outlier gate: a jump against the last accepted raw reading
        gate = self._gate
        if gate is not None and self._have_w_last and t - t_good <= self.params.max_stale_s:
            jump = (w - self._w_last).tolist()
            if any(abs(d) > g for d, g in zip(jump, gate, strict=True)):
                self._run += 1
                if self._run < self.params.outlier_max_consecutive:
                    self.n_outliers += 1
                    return self._reject(t, "outlier")
                flags = "step"
        self._run = 0
        self._w_last[:] = w
        self._have_w_last = True
        # ---- the hand's wrench on the object, world frame (module docstring)
        assert self.bias_ft is not None
        g_minus_a = GRAVITY if acc is None else GRAVITY - acc[:3]
        buf = self._buf9
        buf[:3] = R.T @ g_minus_a
        np.subtract(w, self.bias_ft, out=buf[3:])
        u = ((self._K @ buf).reshape(2, 3) @ R.T).reshape(6)
        # ---- low-pass, then split (eq. 2, 6, 7)
        tau = self.params.time_constant_s
        dt = t - t_good
        k = 1.0 if tau <= 0.0 else -math.expm1(-dt / tau)
        xu, xm = self._xu, self._xm
        xu += k * (u - xu)
        self._t_good = t
        if acc is None and not self._moving:
            # Fast path, equal to split_wrench(xu, 0, g_o) (tested): with no motion
            # wrench beta = 0, and as g_o is a pure +z force, eq. 7 is f_z / |g_o|.
            alpha_raw = float(u[2]) / self._weight_N
            a = float(xu[2]) / self._weight_N
            alpha = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
            u_int = xu.copy()
            u_int[2] -= alpha * self._weight_N
            beta_f = 0.0
        else:
            if acc is None:
                u_mot_raw = self._zero6
                xm -= k * xm  # the motion wrench decays with the filter...
                self._moving = bool(np.abs(xm).max() > _DECAYED)  # ...until it is gone
            else:
                u_mot_raw = motion_wrench(self._obj, acc, (0.0, 0.0, 0.0), R)
                xm += k * (u_mot_raw - xm)
                self._moving = True
            split = split_wrench(xu, xm, self._g_o)
            alpha, beta_f = split.alpha, split.beta_f
            u_int = split.u_int
            # Unclamped single-sample alpha (g_o has only a z force).
            alpha_raw = (float(u[2]) - beta_f * float(u_mot_raw[2])) / self._weight_N
        f = xu[:3].copy()
        f.flags.writeable = False
        u_int.flags.writeable = False
        est = LoadShareEstimate(t, alpha, alpha_raw, f, u_int, beta_f, True, 0.0, flags)
        self._last = est
        return est

    def _update_compiled(
        self, t: float, w: np.ndarray, q: np.ndarray, acc: np.ndarray | None
    ) -> LoadShareEstimate:
        """:meth:`update` of a sample of the right shapes with the kernel (the reference's results).

        The kernel has one compiled type: arrays that are not C-contiguous and
        writable (a read-only or strided caller's array) are copied first.
        """
        if not w.flags.carray:
            w = np.array(w)
        if not q.flags.carray:
            q = np.array(q)
        if acc is None:
            acc = self._no_accel
        elif not acc.flags.carray:
            acc = np.array(acc)
        row = self._row
        if row == _ARENA_ROWS:  # a fresh block for the next estimates' arrays
            self._arena = np.empty((_ARENA_ROWS, 9))
            self._arena_ro = self._arena.view()
            self._arena_ro.flags.writeable = False
            row = 0
        code, alpha_raw, alpha, beta_f = _update_kernel(
            t, w, q, acc, self._state, self._kernel_params, _AT, self._arena, row
        )
        if code == 1:
            self.n_outliers += 1
            return self._reject(t, "outlier")
        if code > 2:
            return self._reject(t, _KERNEL_FLAGS[code])
        self._row = row + 1
        out = self._arena_ro  # read-only views of the row the kernel wrote
        est = LoadShareEstimate(
            t, alpha, alpha_raw, out[row, 6:], out[row, :6], beta_f, True, 0.0, _KERNEL_FLAGS[code]
        )
        self._last = est
        return est

    def _reject(self, t: float, flag: str) -> LoadShareEstimate:
        if self._calibrating:
            self.n_rejected += 1
            return self._calibrating_estimate(t, "calibrating|" + flag)
        return self._hold(t, flag)

    def _calibrating_estimate(self, t: float, flags: str) -> LoadShareEstimate:
        prior = 1.0 if self._cal_in_hand else 0.0
        f = self._g_o[:3] * prior
        return LoadShareEstimate(
            t, prior, prior, _readonly(f), self._zero6, 0.0, False, math.inf, flags
        )

    def _calibration_step(self, t: float, w: np.ndarray, R: np.ndarray) -> LoadShareEstimate:
        r = w - self._reading_at_rest(R[None], self._cal_in_hand)[0]
        self._cal_sum += r
        self._cal_sq += r * r
        self._cal_n += 1
        if self._cal_n == 1:
            self._cal_t0 = t
        self._cal_t1 = t
        self._t_good = t  # stamps must keep increasing through the calibration
        if t - self._cal_t0 < self.params.calibration_duration_s:
            return self._calibrating_estimate(t, "calibrating")
        if self._calibration_problem(self._cal_sum, self._cal_sq, self._cal_n):
            self.n_calibration_restarts += 1
            self._cal_restart()
            return self._calibrating_estimate(t, "calibrating|recalibrating")
        self._finish_calibration(self._cal_sum, self._cal_sq, self._cal_n, self._cal_in_hand, t)
        assert self._last is not None
        return self._last
