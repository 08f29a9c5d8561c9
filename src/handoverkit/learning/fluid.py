"""Learning the fluid controller's coupled dynamical systems from demonstrations (seed 000 V-A).

:func:`fit_fluid_model` turns processed handover demonstrations
(:class:`~handoverkit.learning.demos.ProcessedDemo`) into the
:class:`~handoverkit.motion.cds.FluidModel` that the controller evaluates
(:mod:`handoverkit.motion.cds` explains the systems, the continuous ``z``,
the coupling feed-forward and the stability correction). Seventeen
full-covariance GMMs are fitted with scikit-learn
(:func:`~handoverkit.motion.gmr.fit_gmm`), the number of components of each
chosen by BIC over ``K = 1 .. max_components`` (default 6), in this order
(later inputs use the earlier, tabulated, attractors), per role:

==================  ===============================================  ===================
GMM                 dims                                             samples
==================  ===============================================  ===================
``attractor``       giver ``(alpha_g, p_g)``, receiver ``(z, p_r)``  giver: passing only
``arm``             ``(p - g(s), p_dot - g'(s) s_dot)``              all
``orientation``     ``(z, rotvec(q_rel))``                           all
``angular``         ``(e, w - J_l(g_o) g_o'(z) z_dot)``              all
``grip_attractor``  ``(z, u)``                                       all
``grip``            ``(u - g_h(z), u_dot - g_h'(z) z_dot)``          all
==================  ===============================================  ===================

Every GMM over ``z`` (the receiver's ``attractor``, both roles'
``orientation`` and ``grip_attractor``) is two: one fitted on the samples
with ``z < 0`` (the passing branch, under the name above) and one on those
with ``z >= 0`` (``<name>_approach``), joined at ``z = 0``
(:class:`~handoverkit.motion.cds.RoleModel`). Fitted as one, a component of
the approach's steep end (the receiver's hand still 2-3 cm short while the
giver's distance is already below 1 cm) stretched its line into the passing
branch, where every demonstrated receiver holds still: the learned receiver
then moved its attractor 5 cm down as the first 2 % of the load came to it,
pushing the object down and so its own share back to nothing.

with ``s = alpha_g`` (giver) or ``z`` (receiver), ``e = rotvec(q_rel
conj(q_att(z)))``, ``w`` the demonstrated world angular velocity rotated into
the handover frame (``R(q_ho)^T w``), ``g'`` the tables' slopes and the
master's rates from the recording: ``alpha_dot_g`` a Savitzky-Golay
derivative of ``alpha_g`` (2nd order, ~50 ms), ``z_dot`` by the chain rule
(:func:`~handoverkit.motion.cds.z_dot_of_batch` of the giver's recorded
position, velocity, ``alpha_g`` and ``alpha_dot_g``). Each ``f`` is thus
learned on the error dynamics (velocity less the attractor's own motion),
as the feed-forward form of :mod:`handoverkit.motion.cds` needs. The giver's
attractor is fitted on the passing phase alone (``alpha_g < alpha_full``):
during the approach ``alpha_g = 1`` at every position of the reach, so
``E[p_g | alpha_g = 1]`` over those samples would be the middle of the reach,
not the handover pose; eq. 8 fixes ``g_g(1) = p_g,ho`` a priori instead
(:class:`~handoverkit.motion.cds.TabulatedConditional`'s anchor: the small
``E[p_g | alpha_g = 1]`` of the passing-phase GMM is subtracted).

Which samples. Each demonstration is used from the giver's motion onset (it
has moved 5 % of its first distance to the handover position: the DS has no
notion of "go", and samples at rest at the start would teach it a spurious
equilibrium there) to the release (``alpha_g`` first at or below
``1 - alpha_full`` after the passing began; the whole demonstration when it
never passes); the retreat after the release is not modelled. The passing
phase is the transfer that ends the demonstration, the last time ``alpha_g``
falls below ``alpha_full``. An earlier fall that came back to ``alpha_full``
is a false start: the simulated receivers' hands rise from the hip and can
bump the object from below, lifting part or all of its weight, 10-30 cm from
where the handover then happens. Such a demonstration is used from the
sample at which ``alpha_g`` came back to ``alpha_full`` after its last false
start. Learned as passing, the false starts taught the receiver's attractor
that the passing begins 5 cm below its handover position (6 of the 17
packaged demonstrations have one). The used part
is subsampled evenly in time, ``n_approach`` samples before the passing phase
and ``n_passing`` in it (default 60 and 40), so the short passing phase is
not drowned by the reach and the fit's cost does not grow with the recording
rate: 25 demonstrations give 2500 samples per GMM (1000 for the giver's
attractor) whatever their length. The fit of 25 synthetic demonstrations at
1 kHz takes 8-10 s here (2 cores, lightly loaded; twice that under load).
Speed bounds are the largest speeds over every used sample (not only the
subsampled ones); grip rates are Savitzky-Golay derivatives like
``alpha_dot_g``.

:func:`holdout_error` integrates the learned systems from a demonstration's
first used sample with its recorded ``alpha_g(t)`` (and rate) as the master
and reports how far the reproduction strays; :func:`plot_fluid_model` draws
the learned attractors over the demonstrations like seed 000 Fig. 6-7;
:func:`learn_fluid` fits and writes the model and its figure (what ``handoverkit
learn fluid`` runs); :func:`save_fluid_model` writes a model file.
:func:`synthetic_demos` makes hand-built demonstrations with the structure
seed 000 IV-B reports (for tests, benchmarks and examples).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.signal import savgol_filter

from handoverkit.errors import ConfigError, InputError, OutputError
from handoverkit.learning.demos import ProcessedDemo
from handoverkit.motion.cds import (
    ALPHA_FULL,
    ALPHA_ZERO,
    FLOOR_FRACTION,
    GAIN_FACTOR,
    RHO_ANGULAR,
    RHO_ARM,
    RHO_GRIP,
    FluidModel,
    RoleModel,
    TabulatedConditional,
    left_jacobian_times,
    z_dot_of_batch,
    z_of_batch,
)
from handoverkit.motion.gmr import GaussianMixtureModel, fit_gmm
from handoverkit.recording import atomic_write
from handoverkit.spatial import (
    axis_angle_from_quat,
    integrate_quat,
    matrix_from_quat,
    quat_conj,
    quat_error,
    quat_from_axis_angle,
    quat_mul,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "HoldoutReport",
    "fit_fluid_model",
    "fluid_figure",
    "holdout_error",
    "learn_fluid",
    "plot_fluid_model",
    "save_fluid_model",
    "synthetic_demos",
]

ONSET_FRACTION = 0.05
"""The giver's motion starts when it has moved this fraction of its first distance to the
handover position away from where it was (robust to velocity noise at rest)."""

RATE_WINDOW_S = 0.05
"""Savitzky-Golay window of the grip-force and load-share derivatives, s."""

_N_GMMS = 17


# --------------------------------------------------------------------------- samples


@dataclass(frozen=True)
class _Window:
    """The used samples of one demonstration: ``[start, stop)``, passing from ``passing``."""

    start: int
    passing: int  # first passing sample (== stop when it never passes)
    stop: int


def _window(demo: ProcessedDemo, alpha_full: float) -> _Window:
    a = demo.alpha_g
    below = a < alpha_full
    # The transfer that ends the demonstration: the last entry into alpha_g < alpha_full.
    # An earlier one that returned to alpha_full is a false start (module docstring).
    entries = np.flatnonzero(below & ~np.concatenate(([False], below[:-1])))
    passing = int(entries[-1]) if entries.size else demo.n
    released = np.flatnonzero(a[passing:] <= 1.0 - alpha_full)
    stop = passing + int(released[0]) + 1 if released.size else demo.n
    travel = np.linalg.norm(demo.p_giver[:stop] - demo.p_giver[0], axis=1)
    moved = np.flatnonzero(travel > ONSET_FRACTION * float(np.linalg.norm(demo.p_giver[0])))
    start = int(moved[0]) if moved.size else 0
    if entries.size > 1:  # from the return to alpha_full that ended the last false start
        back = entries[-2] + int(np.flatnonzero(~below[entries[-2] : passing])[0])
        start = max(start, back)
    start = min(start, max(passing - 1, 0), demo.n - 2)  # at least two used samples
    return _Window(start=start, passing=max(passing, start), stop=min(max(stop, start + 2), demo.n))


def _even(lo: int, hi: int, n: int) -> np.ndarray:
    """Up to ``n`` distinct indices evenly spread over ``[lo, hi)``."""
    if hi <= lo or n <= 0:
        return np.zeros(0, dtype=int)
    return np.unique(np.round(np.linspace(lo, hi - 1, n)).astype(int))


def _rate(demo: ProcessedDemo, u: np.ndarray) -> np.ndarray:
    """``du/dt`` by a Savitzky-Golay derivative (2nd order, :data:`RATE_WINDOW_S`)."""
    dt = float(np.median(np.diff(demo.t_s)))
    win = round(RATE_WINDOW_S / dt) | 1
    win = max(5, win)
    if win > demo.n:
        return np.gradient(u, demo.t_s)
    return savgol_filter(u, win, 2, deriv=1, delta=dt)


@dataclass(frozen=True)
class _Samples:
    """Per-sample quantities of one role, concatenated over the demonstrations."""

    alpha: np.ndarray  # (n,)
    alpha_dot: np.ndarray  # (n,), 1/s
    z: np.ndarray  # (n,)
    z_dot: np.ndarray  # (n,)
    passing: np.ndarray  # (n,) bool
    p: np.ndarray  # (n, 3)
    v: np.ndarray  # (n, 3)
    q: np.ndarray  # (n, 4)
    w_ho: np.ndarray  # (n, 3)
    u: np.ndarray  # (n,)
    u_dot: np.ndarray  # (n,)


def _role_samples(
    demos: Sequence[ProcessedDemo],
    windows: Sequence[_Window],
    role: str,
    n_approach: int,
    n_passing: int,
    alpha_full: float,
    alpha_zero: float,
) -> tuple[_Samples, dict[str, float]]:
    """The subsampled GMM data of ``role`` and the role's bounds over every used sample."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in _Samples.__dataclass_fields__}
    v_max = w_max = u_dot_max = u_max = 0.0
    for demo, win in zip(demos, windows, strict=True):
        p = getattr(demo, f"p_{role}")
        v = getattr(demo, f"v_{role}")
        q = getattr(demo, f"q_{role}")
        w_world = getattr(demo, f"w_{role}")
        u = getattr(demo, f"grip_{role}_N")
        q_ho = getattr(demo, f"q_{role}_ho")
        w_ho = w_world @ matrix_from_quat(q_ho)  # rows R^T w
        u_dot = _rate(demo, u)
        a_dot = _rate(demo, demo.alpha_g)
        z = z_of_batch(demo.p_giver, demo.alpha_g, alpha_full=alpha_full, alpha_zero=alpha_zero)
        z_dot = z_dot_of_batch(
            demo.p_giver,
            demo.v_giver,
            demo.alpha_g,
            a_dot,
            alpha_full=alpha_full,
            alpha_zero=alpha_zero,
        )
        used = slice(win.start, win.stop)
        v_max = max(v_max, float(np.linalg.norm(v[used], axis=1).max()))
        w_max = max(w_max, float(np.linalg.norm(w_ho[used], axis=1).max()))
        u_dot_max = max(u_dot_max, float(np.abs(u_dot[used]).max()))
        u_max = max(u_max, float(u[used].max()))
        idx = np.concatenate(
            [_even(win.start, win.passing, n_approach), _even(win.passing, win.stop, n_passing)]
        )
        parts["alpha"].append(demo.alpha_g[idx])
        parts["alpha_dot"].append(a_dot[idx])
        parts["z"].append(z[idx])
        parts["z_dot"].append(z_dot[idx])
        parts["passing"].append(idx >= win.passing)
        parts["p"].append(p[idx])
        parts["v"].append(v[idx])
        parts["q"].append(q[idx])
        parts["w_ho"].append(w_ho[idx])
        parts["u"].append(u[idx])
        parts["u_dot"].append(u_dot[idx])
    samples = _Samples(**{k: np.concatenate(v) for k, v in parts.items()})
    bounds = {
        "v_max_mps": v_max,
        "w_max_radps": w_max,
        "grip_rate_max_Nps": u_dot_max,
        "grip_max_N": u_max,
    }
    for name, value in bounds.items():
        if not value > 0.0:
            raise InputError(
                f"fit_fluid_model: the {role}'s {name} over the demonstrations is {value!r}; "
                "expected motion and a grip force in them"
            )
    return samples, bounds


# --------------------------------------------------------------------------- fitting


def fit_fluid_model(
    demos: Sequence[ProcessedDemo],
    *,
    seed: int = 0,
    max_components: int = 6,
    progress: bool = False,
    n_approach: int = 60,
    n_passing: int = 40,
    alpha_full: float = ALPHA_FULL,
    alpha_zero: float = ALPHA_ZERO,
    rho_arm_per_s: float = RHO_ARM,
    rho_angular_per_s: float = RHO_ANGULAR,
    rho_grip_per_s: float = RHO_GRIP,
    floor_fraction: float = FLOOR_FRACTION,
    gain_factor: float = GAIN_FACTOR,
) -> FluidModel:
    """Fit the seventeen GMMs of seed 000 eq. 8-10 (and the angular systems) to demonstrations.

    Args:
        demos: processed demonstrations (at least two; at least one with a
            passing phase, ``alpha_g < alpha_full``).
        seed: seed of every GMM's k-means initialisation (equal seeds and
            demonstrations give identical models).
        max_components: the largest ``K`` BIC chooses from, per GMM, >= 1.
        progress: show a progress bar (stderr) over the seventeen fits.
        n_approach, n_passing: samples per demonstration before and in the
            passing phase (module docstring), >= 1.
        alpha_full, alpha_zero: the load shares of :func:`~handoverkit.motion.cds.z_of`.
        rho_arm_per_s, rho_angular_per_s, rho_grip_per_s, floor_fraction, gain_factor: the
            stability correction's constants stored in the model
            (:class:`~handoverkit.motion.cds.FluidModel`).

    Returns:
        The model; its ``info`` lists the demonstrations, the seed, the
        samples and the components of each GMM.

    Raises:
        ConfigError: a parameter out of range.
        InputError: too few demonstrations or samples, no passing phase, no motion.
        NotAvailableError: scikit-learn is not installed.
    """
    for name, value in (
        ("max_components", max_components),
        ("n_approach", n_approach),
        ("n_passing", n_passing),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"fit_fluid_model.{name}: expected an int >= 1, got {value!r}")
    demos = list(demos)
    bad = [i for i, d in enumerate(demos) if not isinstance(d, ProcessedDemo)]
    if bad:
        raise InputError(f"fit_fluid_model: demos[{bad[0]}] is not a ProcessedDemo")
    if len(demos) < 2:
        raise InputError(f"fit_fluid_model: expected at least 2 demonstrations, got {len(demos)}")
    if not 0.0 < alpha_zero < alpha_full <= 1.0:
        raise ConfigError(
            "fit_fluid_model: expected 0 < alpha_zero < alpha_full <= 1, got "
            f"{alpha_zero!r}, {alpha_full!r}"
        )
    windows = [_window(d, alpha_full) for d in demos]
    if all(w.passing >= w.stop for w in windows):
        raise InputError(
            f"fit_fluid_model: no demonstration has a passing phase (alpha_g < {alpha_full})"
        )
    giver, giver_bounds = _role_samples(
        demos, windows, "giver", n_approach, n_passing, alpha_full, alpha_zero
    )
    receiver, receiver_bounds = _role_samples(
        demos, windows, "receiver", n_approach, n_passing, alpha_full, alpha_zero
    )
    z_max = float(max(giver.z.max(), 1e-3))
    bar = None
    if progress:
        from handoverkit.progress import SimProgress

        bar = SimProgress(_N_GMMS, description="learning the fluid model", unit="GMMs")
    components: dict[str, int] = {}

    def fit(name: str, data: np.ndarray) -> GaussianMixtureModel:
        gmm = fit_gmm(data, max_components=max_components, seed=seed)
        components[name] = gmm.n_components
        if bar is not None:
            bar.update(1)
        return gmm

    try:
        roles = {}
        for role, smp, bounds in (
            ("giver", giver, giver_bounds),
            ("receiver", receiver, receiver_bounds),
        ):
            if role == "giver":
                sel = smp.passing
                s, s_dot, lo, hi, anchor = smp.alpha, smp.alpha_dot, 0.0, 1.0, True
            else:
                sel = np.ones(len(smp.z), dtype=bool)
                s, s_dot, lo, hi, anchor = smp.z, smp.z_dot, -1.0, z_max, False
            gmms: dict[str, GaussianMixtureModel] = {}

            def fit_z(
                name: str,
                y: np.ndarray,
                smp: _Samples = smp,
                role: str = role,
                gmms: dict[str, GaussianMixtureModel] = gmms,
            ) -> None:
                # Each branch of z apart (RoleModel): passing below 0, approach at and above.
                for key, side in ((name, smp.z < 0.0), (f"{name}_approach", smp.z >= 0.0)):
                    gmms[key] = fit(f"{role}.{key}", np.column_stack([smp.z[side], y[side]]))

            if role == "giver":
                gmms["attractor"] = fit(f"{role}.attractor", np.column_stack([s[sel], smp.p[sel]]))
                g = TabulatedConditional(gmms["attractor"], [1, 2, 3], lo, hi, anchor_hi=anchor)
            else:
                fit_z("attractor", smp.p)
                g = TabulatedConditional(
                    gmms["attractor"], [1, 2, 3], lo, hi, approach=gmms["attractor_approach"]
                )
            x_arm = smp.p - g.batch(s)
            v_err = smp.v - g.slope_batch(s) * s_dot[:, None]  # the error dynamics
            gmms["arm"] = fit(f"{role}.arm", np.column_stack([x_arm, v_err]))
            r = axis_angle_from_quat(smp.q)
            fit_z("orientation", r)
            g_o = TabulatedConditional(
                gmms["orientation"], [1, 2, 3], -1.0, z_max, approach=gmms["orientation_approach"]
            )
            rv_att = g_o.batch(smp.z)
            e = _rotation_error(smp.q, rv_att)
            w_att = left_jacobian_times(rv_att, g_o.slope_batch(smp.z) * smp.z_dot[:, None])
            gmms["angular"] = fit(f"{role}.angular", np.column_stack([e, smp.w_ho - w_att]))
            fit_z("grip_attractor", smp.u[:, None])
            g_h = TabulatedConditional(
                gmms["grip_attractor"], [1], -1.0, z_max, approach=gmms["grip_attractor_approach"]
            )
            raw = g_h.batch(smp.z)[:, 0]
            target = np.clip(raw, 0.0, bounds["grip_max_N"])
            held = (raw <= 0.0) | (raw >= bounds["grip_max_N"])
            slope = np.where(held, 0.0, g_h.slope_batch(smp.z)[:, 0])
            u_err = smp.u_dot - slope * smp.z_dot
            gmms["grip"] = fit(f"{role}.grip", np.column_stack([smp.u - target, u_err]))
            roles[role] = RoleModel(
                attractor=gmms["attractor"],
                arm=gmms["arm"],
                orientation=gmms["orientation"],
                angular=gmms["angular"],
                grip_attractor=gmms["grip_attractor"],
                grip=gmms["grip"],
                v_max_mps=bounds["v_max_mps"],
                w_max_radps=bounds["w_max_radps"],
                grip_rate_max_Nps=bounds["grip_rate_max_Nps"],
                grip_max_N=bounds["grip_max_N"],
                attractor_approach=gmms.get("attractor_approach"),
                orientation_approach=gmms["orientation_approach"],
                grip_attractor_approach=gmms["grip_attractor_approach"],
            )
    finally:
        if bar is not None:
            bar.close()
    info: dict[str, Any] = {
        "method": "GMM/GMR coupled dynamical systems, seed 000 V-A (handoverkit.learning.fluid)",
        "n_demos": len(demos),
        "sources": [d.source for d in demos],
        "seed": int(seed),
        "max_components": max_components,
        "criterion": "bic",
        "n_approach": n_approach,
        "n_passing": n_passing,
        "samples": {"all": len(giver.z), "giver_passing": int(giver.passing.sum())},
        "components": components,
    }
    return FluidModel(
        giver=roles["giver"],
        receiver=roles["receiver"],
        z_max_m=z_max,
        alpha_full=alpha_full,
        alpha_zero=alpha_zero,
        rho_arm_per_s=rho_arm_per_s,
        rho_angular_per_s=rho_angular_per_s,
        rho_grip_per_s=rho_grip_per_s,
        floor_fraction=floor_fraction,
        gain_factor=gain_factor,
        info=info,
    )


def _rotation_error(q_rel: np.ndarray, rotvec_att: np.ndarray) -> np.ndarray:
    """``rotvec(q_rel conj(q_att))`` per row, the short way (the tick's ``e``)."""
    return quat_error(q_rel, quat_from_axis_angle(rotvec_att))


# --------------------------------------------------------------------------- files


def save_fluid_model(model: FluidModel, path: str | os.PathLike[str]) -> Path:
    """Write ``model`` as JSON (:meth:`FluidModel.to_json`), atomically.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ConfigError: ``model`` is not a FluidModel.
        MissingFileError: the folder of ``path`` does not exist.
        OutputError: the file cannot be written there.
    """
    if not isinstance(model, FluidModel):
        raise ConfigError(f"save_fluid_model: expected a FluidModel, got {type(model).__name__}")
    data = model.to_json().encode("utf-8")
    try:
        with atomic_write(path) as fh:
            fh.write(data)
    except OSError as exc:
        if isinstance(exc, FileNotFoundError):  # MissingFileError derives from it
            raise
        raise OutputError(f"save_fluid_model: cannot write {str(path)!r}: {exc}") from exc
    return Path(path)


# --------------------------------------------------------------------------- reproduction


@dataclass(frozen=True, eq=False)
class HoldoutReport:
    """How well the learned systems reproduce demonstrations (:func:`holdout_error`).

    Every array has one entry per demonstration; RMS over the used samples
    (time-aligned: the reproduction at a sample's time against that sample).

    Attributes:
        sources: the demonstrations' sources.
        giver_position_rms_m, receiver_position_rms_m: position error, m.
        giver_position_final_m, receiver_position_final_m: position error at
            the last used sample (the release), m.
        giver_angle_rms_rad, receiver_angle_rms_rad: orientation error (the
            angle between reproduced and recorded), rad.
        giver_grip_rms_N, receiver_grip_rms_N: grip-force error, N.
    """

    sources: tuple[str, ...]
    giver_position_rms_m: np.ndarray
    receiver_position_rms_m: np.ndarray
    giver_position_final_m: np.ndarray
    receiver_position_final_m: np.ndarray
    giver_angle_rms_rad: np.ndarray
    receiver_angle_rms_rad: np.ndarray
    giver_grip_rms_N: np.ndarray
    receiver_grip_rms_N: np.ndarray

    def summary(self) -> dict[str, float]:
        """Mean and max over the demonstrations of each error (``<name>_mean``, ``<name>_max``)."""
        out: dict[str, float] = {}
        for name in self.__dataclass_fields__:
            if name == "sources":
                continue
            v = getattr(self, name)
            out[f"{name}_mean"] = float(np.mean(v))
            out[f"{name}_max"] = float(np.max(v))
        return out


def holdout_error(
    model: FluidModel, demos: Sequence[ProcessedDemo], *, dt_s: float = 0.005
) -> HoldoutReport:
    """Reproduce each demonstration with the learned systems and measure the error.

    Both roles start at the demonstration's first used sample (motion onset,
    module docstring) with its positions, orientations and grip forces; the
    recorded ``alpha_g(t)`` drives the giver, and the receiver follows ``z``
    of the *reproduced* giver (:func:`~handoverkit.motion.cds.z_of`). Explicit
    Euler steps of about ``dt_s`` (a whole number of sample periods) to the
    release; the grip forces integrate their DS's rate.

    Args:
        model: the learned model.
        demos: the demonstrations to reproduce (held out of the fit for an honest figure).
        dt_s: integration step, s, > 0.

    Returns:
        The per-demonstration errors.

    Raises:
        InputError: no demonstrations.
        ConfigError: a bad ``dt_s``.
    """
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
        raise ConfigError(f"holdout_error.dt_s: expected a finite number > 0, got {dt_s!r}")
    demos = list(demos)
    if not demos:
        raise InputError("holdout_error: expected at least one demonstration, got none")
    giver_ds, receiver_ds = model.giver_ds(), model.receiver_ds()
    rows: dict[str, list[float]] = {
        k: [] for k in HoldoutReport.__dataclass_fields__ if k != "sources"
    }
    for demo in demos:
        win = _window(demo, model.alpha_full)
        dt_demo = float(np.median(np.diff(demo.t_s)))
        stride = max(1, round(dt_s / dt_demo))
        idx = np.arange(win.start, win.stop, stride)
        t = demo.t_s[idx]
        a_dot = _rate(demo, demo.alpha_g)
        pg, qg, ug = (
            demo.p_giver[win.start].copy(),
            demo.q_giver[win.start],
            demo.grip_giver_N[win.start],
        )
        pr, qr, ur = (
            demo.p_receiver[win.start].copy(),
            demo.q_receiver[win.start],
            demo.grip_receiver_N[win.start],
        )
        out = {k: np.empty((len(idx), 3)) for k in ("pg", "pr")}
        outq = {k: np.empty((len(idx), 4)) for k in ("qg", "qr")}
        outu = {k: np.empty(len(idx)) for k in ("ug", "ur")}
        for j, i in enumerate(idx):
            out["pg"][j], out["pr"][j] = pg, pr
            outq["qg"][j], outq["qr"][j] = qg, qr
            outu["ug"][j], outu["ur"][j] = ug, ur
            if j + 1 == len(idx):
                break
            h = float(t[j + 1] - t[j])
            tg = giver_ds.step(pg, qg, float(demo.alpha_g[i]), ug, alpha_dot_g=float(a_dot[i]))
            tr = receiver_ds.step(pr, qr, tg.z, ur, z_dot=tg.z_dot)
            pg = pg + h * tg.v
            pr = pr + h * tr.v
            qg = integrate_quat(qg, tg.omega, h)
            qr = integrate_quat(qr, tr.omega, h)
            ug = ug + h * tg.grip_rate
            ur = ur + h * tr.grip_rate
        for role, key in (("giver", "g"), ("receiver", "r")):
            dp = np.linalg.norm(out[f"p{key}"] - getattr(demo, f"p_{role}")[idx], axis=1)
            rows[f"{role}_position_rms_m"].append(float(np.sqrt(np.mean(dp * dp))))
            rows[f"{role}_position_final_m"].append(float(dp[-1]))
            ang = np.linalg.norm(
                quat_error(getattr(demo, f"q_{role}")[idx], outq[f"q{key}"]), axis=1
            )
            rows[f"{role}_angle_rms_rad"].append(float(np.sqrt(np.mean(ang * ang))))
            du = outu[f"u{key}"] - getattr(demo, f"grip_{role}_N")[idx]
            rows[f"{role}_grip_rms_N"].append(float(np.sqrt(np.mean(du * du))))
    return HoldoutReport(
        sources=tuple(d.source for d in demos), **{k: np.array(v) for k, v in rows.items()}
    )


# --------------------------------------------------------------------------- figures


def fluid_figure(model: FluidModel, demos: Sequence[ProcessedDemo], *, dpi: int = 150) -> Figure:
    """The learned attractors over the demonstrations, like seed 000 Fig. 6-7 (unsaved).

    Four panels: (a) the giver's attractor ``g_g(alpha_g)`` (z component,
    x and y dashed) over the passing-phase samples; (b) the grip attractors
    ``g_h(z(alpha_g))`` of both roles over the grip forces in the passing
    phase (Fig. 6), ``z`` taken at the handover position; (c) the giver-minus-
    receiver height ``p_g,z - p_r,z`` (world, i.e. with the handover poses
    added back) against ``alpha_g`` (Fig. 7), the model's curve
    ``g_g,z - g_r,z`` shifted by the demonstrations' mean handover-pose
    difference; (d) the receiver's attractor ``g_r(z)`` over all used samples.

    Args:
        model: the learned model.
        demos: demonstrations to draw as points (any, fitted or held out).
        dpi: resolution, in ``[50, 600]``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if isinstance(dpi, bool) or not isinstance(dpi, int) or not 50 <= dpi <= 600:
        raise ConfigError(f"fluid_figure.dpi: expected an int in [50, 600], got {dpi!r}")
    giver_ds, receiver_ds = model.giver_ds(), model.receiver_ds()
    fig = Figure(figsize=(10.0, 7.5), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(2, 2)
    alpha = np.linspace(0.0, 1.0, 201)
    z_pass = z_of_batch(
        np.zeros((len(alpha), 3)), alpha, alpha_full=model.alpha_full, alpha_zero=model.alpha_zero
    )
    g_g = giver_ds.arm.attractor_table.batch(alpha)
    g_r_pass = receiver_ds.arm.attractor_table.batch(z_pass)
    grip_g = np.clip(giver_ds.grip.attractor_table.batch(z_pass)[:, 0], 0, giver_ds.grip.grip_max)
    grip_r = np.clip(
        receiver_ds.grip.attractor_table.batch(z_pass)[:, 0], 0, receiver_ds.grip.grip_max
    )
    offsets = []
    for k, demo in enumerate(demos):
        win = _window(demo, model.alpha_full)
        sl = slice(win.passing, win.stop)
        a = demo.alpha_g[sl]
        label = "demonstrations" if k == 0 else None
        ax[0, 0].plot(a, demo.p_giver[sl, 2], ".", ms=2, color="0.6", label=label)
        ax[0, 1].plot(a, demo.grip_giver_N[sl], "+", ms=3, color="#9ecae1", label=label and "giver")
        ax[0, 1].plot(
            a, demo.grip_receiver_N[sl], "x", ms=3, color="#fcbba1", label=label and "receiver"
        )
        offset = demo.p_giver_ho[2] - demo.p_receiver_ho[2]
        offsets.append(offset)
        dz = demo.p_giver[sl, 2] - demo.p_receiver[sl, 2] + offset
        ax[1, 0].plot(a, dz, ".", ms=2, color="0.6", label=label)
        used = slice(win.start, win.stop)
        z = z_of_batch(
            demo.p_giver[used],
            demo.alpha_g[used],
            alpha_full=model.alpha_full,
            alpha_zero=model.alpha_zero,
        )
        ax[1, 1].plot(z, demo.p_receiver[used], ".", ms=1, color="0.7")
    ax[0, 0].plot(alpha, g_g[:, 2], color="#1f77b4", lw=2, label="g_g(alpha), z")
    ax[0, 0].plot(alpha, g_g[:, 0], "--", color="#1f77b4", lw=1, label="x")
    ax[0, 0].plot(alpha, g_g[:, 1], ":", color="#1f77b4", lw=1, label="y")
    ax[0, 0].set(xlabel="giver load share alpha_g", ylabel="giver position - handover, m")
    ax[0, 0].set_title("(a) giver attractor, g_g(1) = 0", fontsize=10)
    ax[0, 1].plot(alpha, grip_g, color="#1f77b4", lw=2, label="g_h giver")
    ax[0, 1].plot(alpha, grip_r, color="#d62728", lw=2, label="g_h receiver")
    ax[0, 1].set(xlabel="giver load share alpha_g", ylabel="grip force, N")
    ax[0, 1].set_title("(b) grip attractors over the passing phase (Fig. 6)", fontsize=10)
    mean_offset = float(np.mean(offsets)) if offsets else 0.0
    ax[1, 0].plot(alpha, g_g[:, 2] - g_r_pass[:, 2] + mean_offset, color="k", lw=2, label="model")
    ax[1, 0].axhline(mean_offset, color="0.4", lw=0.8, ls=":")
    ax[1, 0].set(xlabel="giver load share alpha_g", ylabel="p_g,z - p_r,z (world), m")
    ax[1, 0].set_title("(c) giver minus receiver height (Fig. 7)", fontsize=10)
    z_grid = np.linspace(-1.0, model.z_max_m, 301)
    g_r = receiver_ds.arm.attractor_table.batch(z_grid)
    for j, (axis, color) in enumerate(zip("xyz", ("#2ca02c", "#9467bd", "#d62728"), strict=True)):
        ax[1, 1].plot(z_grid, g_r[:, j], color=color, lw=2, label=f"g_r(z), {axis}")
    ax[1, 1].axvline(0.0, color="0.4", lw=0.8, ls=":")
    ax[1, 1].set(xlabel="z (passing < 0 < approach, m)", ylabel="receiver position - handover, m")
    ax[1, 1].set_title("(d) receiver attractor over z", fontsize=10)
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    fig.suptitle(
        f"Fluid handover model: {model.info.get('n_demos', '?')} demonstrations", fontsize=11
    )
    return fig


def plot_fluid_model(
    model: FluidModel,
    demos: Sequence[ProcessedDemo],
    path: str | os.PathLike[str],
    *,
    dpi: int = 150,
) -> Path:
    """Write :func:`fluid_figure` as a PNG, atomically.

    Returns:
        The path written.

    Raises:
        ConfigError: a bad ``dpi``.
        MissingFileError: the output folder does not exist.
    """
    fig = fluid_figure(model, demos, dpi=dpi)
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)


def learn_fluid(
    demos: Sequence[ProcessedDemo],
    out_path: str | os.PathLike[str],
    *,
    seed: int = 0,
    progress: bool = True,
) -> Path:
    """Fit the fluid model, write it to ``out_path`` and its figure beside it.

    The figure is ``out_path`` with the suffix ``.png`` (``model.json`` ->
    ``model.png``). What ``handoverkit learn fluid`` runs.

    Returns:
        ``out_path`` as a :class:`~pathlib.Path`.

    Raises:
        The errors of :func:`fit_fluid_model` and :func:`save_fluid_model`.
    """
    out = Path(out_path)
    if not out.parent.is_dir():  # fail before minutes of fitting
        from handoverkit.errors import MissingFileError

        raise MissingFileError(
            f"learn_fluid: cannot write {str(out)!r}: folder {str(out.parent)!r} does not exist"
        )
    demos = list(demos)
    model = fit_fluid_model(demos, seed=seed, progress=progress)
    save_fluid_model(model, out)
    plot_fluid_model(model, demos, out.with_suffix(".png"))
    return out


# --------------------------------------------------------------------------- synthetic demos


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def synthetic_demos(
    n: int = 25,
    *,
    seed: int = 0,
    rate_hz: float = 1000.0,
    noise: bool = True,
    spread: float = 1.0,
) -> list[ProcessedDemo]:
    """Hand-built handover demonstrations with the structure of seed 000 IV-B.

    Not a simulation: kinematics written down so that the learner has a known
    answer. Per demonstration (parameters drawn from ``seed``):

    - the giver waits 0.2-0.4 s, then reaches its handover position on a
      minimum-jerk path (0.9-1.3 s) from 0.3-0.45 m away;
    - the receiver's position is a function of the giver's progress,
      ``p_r = r0 (1 - s)^gamma`` (``s`` the giver's minimum-jerk phase,
      ``gamma`` in ``[0.8, 1.2]``): coupled to the giver (IV-B1);
    - after 0.05-0.15 s of contact ``alpha_g`` falls from 1 to 0 on a
      minimum-jerk ramp of 0.3-0.6 s; meanwhile the giver lowers by 1.5-2.5 cm
      and the receiver rises by as much (Fig. 7); both tilt by a few degrees;
    - grip forces are linear in the load share (Fig. 6): ``u_g = G_g alpha_g``,
      ``u_r = G_r (1 - alpha_g)``, ``G`` in 8-12 N and 6-10 N;
    - orientations (relative to the handover orientation) turn from about
      0.35 rad (a nominal rotation plus up to 0.3 rad about a random axis) to
      0 with the same phases; 0.3 s of rest after the release.

    Every range is scaled about its middle by ``spread`` (1: as above; 0:
    every demonstration the nominal one, up to noise and the handover poses).

    With ``noise``: 0.5 mm on positions (then Savitzky-Golay smoothed and
    differentiated, as IV-A processes), 1 mrad on orientations, 0.02 rad/s on
    angular velocities, 0.003 on ``alpha_g``, 0.15 N on grips.

    Args:
        n: number of demonstrations, >= 1.
        seed: seed of every draw.
        rate_hz: sample rate, Hz, in ``[50, 5000]``.
        noise: add the noise above.
        spread: how much the demonstrations differ, in ``[0, 1]``.

    Returns:
        ``n`` :class:`ProcessedDemo`, sources ``"synthetic-<seed>-<i>"``.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"synthetic_demos.n: expected an int >= 1, got {n!r}")
    if not (isinstance(rate_hz, int | float) and 50.0 <= rate_hz <= 5000.0):
        raise ConfigError(
            f"synthetic_demos.rate_hz: expected a rate in [50, 5000], got {rate_hz!r}"
        )
    if not (isinstance(spread, int | float) and 0.0 <= spread <= 1.0):
        raise ConfigError(f"synthetic_demos.spread: expected a number in [0, 1], got {spread!r}")
    rng = np.random.default_rng(seed)
    dt = 1.0 / float(rate_hz)
    win = max(5, round(0.04 / dt) | 1)

    def draw(lo: float, hi: float, size: int | None = None) -> Any:
        mid = 0.5 * (lo + hi)
        return mid + spread * (rng.uniform(lo, hi, size=size) - mid)

    out = []
    for i in range(n):
        t_go = draw(0.2, 0.4)
        t_reach = draw(0.9, 1.3)
        t_contact = t_go + t_reach
        t_pass0 = t_contact + draw(0.05, 0.15)
        t_pass = draw(0.3, 0.6)
        t_end = t_pass0 + t_pass + 0.3
        t = np.arange(0.0, t_end, dt)
        s = _min_jerk((t - t_go) / t_reach)[:, None]
        alpha = 1.0 - _min_jerk((t - t_pass0) / t_pass)
        load = (1.0 - alpha)[:, None]
        direction = np.array([-1.0, draw(-0.25, 0.25), draw(-0.5, -0.2)])
        p0 = draw(0.3, 0.45) * direction / np.linalg.norm(direction)
        p_g = p0 * (1.0 - s) + load * np.array([0.0, 0.0, -draw(0.015, 0.025)])
        r0 = np.array([draw(0.25, 0.4), draw(-0.08, 0.08), draw(-0.25, -0.1)])
        gamma = draw(0.8, 1.2)
        p_r = r0 * (1.0 - s) ** gamma + load * np.array([0.0, 0.0, draw(0.015, 0.025)])
        rv_g0 = _NOMINAL_ROTVEC_G + spread * _random_rotvec(rng, 0.0, 0.3)
        rv_r0 = _NOMINAL_ROTVEC_R + spread * _random_rotvec(rng, 0.0, 0.3)
        tilt = np.array([0.0, 1.0, 0.0])
        rv_g = rv_g0 * (1.0 - s) + load * tilt * draw(0.03, 0.08)
        rv_r = rv_r0 * (1.0 - s) ** gamma - load * tilt * draw(0.03, 0.08)
        grip_g = draw(8.0, 12.0) * alpha
        grip_r = draw(6.0, 10.0) * (1.0 - alpha)
        if noise:
            alpha = np.clip(alpha + 0.003 * rng.normal(size=alpha.shape), 0.0, 1.0)
            grip_g = np.clip(grip_g + 0.15 * rng.normal(size=grip_g.shape), 0.0, None)
            grip_r = np.clip(grip_r + 0.15 * rng.normal(size=grip_r.shape), 0.0, None)
        arms = {}
        for role, p, rv in (("giver", p_g, rv_g), ("receiver", p_r, rv_r)):
            q = quat_from_axis_angle(rv)
            w_ho = _angular_velocity(q, dt)
            if noise:
                p = p + 0.0005 * rng.normal(size=p.shape)
                q = quat_mul(quat_from_axis_angle(0.001 * rng.normal(size=rv.shape)), q)
                w_ho = w_ho + 0.02 * rng.normal(size=w_ho.shape)
            p_s = savgol_filter(p, win, 3, axis=0) if len(t) > win else p
            v = (
                savgol_filter(p, win, 3, deriv=1, delta=dt, axis=0)
                if len(t) > win
                else (np.gradient(p, dt, axis=0))
            )
            q_ho = quat_from_axis_angle(_random_rotvec(rng, 0.0, math.pi))
            arms[role] = (p_s, v, q / np.linalg.norm(q, axis=1, keepdims=True), w_ho, q_ho)
        p_ho_g = np.array([0.6, 0.0, 1.0]) + rng.uniform(-0.05, 0.05, size=3)
        out.append(
            ProcessedDemo(
                t_s=t,
                p_giver=arms["giver"][0],
                v_giver=arms["giver"][1],
                q_giver=arms["giver"][2],
                w_giver=arms["giver"][3] @ matrix_from_quat(arms["giver"][4]).T,
                p_receiver=arms["receiver"][0],
                v_receiver=arms["receiver"][1],
                q_receiver=arms["receiver"][2],
                w_receiver=arms["receiver"][3] @ matrix_from_quat(arms["receiver"][4]).T,
                alpha_g=alpha,
                grip_giver_N=grip_g,
                grip_receiver_N=grip_r,
                u_int=np.zeros((len(t), 6)),
                p_giver_ho=p_ho_g,
                p_receiver_ho=p_ho_g + np.array([0.10, 0.0, -0.02]),
                q_giver_ho=arms["giver"][4],
                q_receiver_ho=arms["receiver"][4],
                t_ho_s=float(min(t_contact, t[-1])),
                source=f"synthetic-{seed}-{i}",
            )
        )
    return out


_NOMINAL_ROTVEC_G = np.array([0.25, -0.2, 0.1])  # rad, the giver's first relative orientation
_NOMINAL_ROTVEC_R = np.array([-0.2, 0.1, 0.25])  # rad, the receiver's


def _random_rotvec(rng: np.random.Generator, lo: float, hi: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return axis / np.linalg.norm(axis) * rng.uniform(lo, hi)


def _angular_velocity(q: np.ndarray, dt: float) -> np.ndarray:
    """Spatial angular velocity of a quaternion path ``(n, 4)``: ``2 vec(q_dot conj(q))``."""
    q_dot = np.gradient(q, dt, axis=0)
    return 2.0 * quat_mul(q_dot, quat_conj(q))[:, 1:]
