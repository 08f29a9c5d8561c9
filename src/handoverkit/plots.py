"""Figures of a trial: the handover timeline of seed 000 Fig. 10.

:func:`plot_timeline` stacks four panels over a shared time axis: the giver's
load share ``alpha_g`` (ground truth, and the robot's estimate dashed), the
internal force norm ``|f_int|`` (eq. 2), the end-effector speed of both
parties, and their grip forces (sensed solid, commanded dashed). The passing
phase of seed 000 VI-4 is shaded in every panel exactly as
:func:`~handoverkit.metrics.compute_metrics` counts it: each sample with
``eps < alpha_g < 1 - eps`` while both hands touch the object is a grey strip
one sample period wide, so the shaded width is ``passing_time_s`` and a load
share that chatters across the band shows as several strips. Topics that a
trial lacks are left out of their panel (a panel with no data says so), never
faked. :func:`timeline_figure` returns the same figure unsaved.

:func:`plot_haptic` draws the exchanged forces of a robot with tactile
fingertips like seed 004 Fig. 8-9: per fingertip the normal force ``f_n``,
the tangential force ``f_t = hypot(f_t1, f_t2)`` and the torsional moment
``tau_n`` (the load of the limit-surface law, seed 004 II-A), the grasp force
(commanded, accepted by the 50 Hz gripper, sensed, and the static
limit-surface contribution ``f_nLS`` of eq. 3), and the haptic cues of the
R2H state machine (seed 004 III-B: ``f_z^w`` against ``nu_s f_z,i`` and
``nu_w f_z,i`` of eq. 17-18, ``f_z^w`` and ``f_pull`` against ``phi_z`` and
``phi_p`` of eq. 19). The controller's state (``/<role>/phase``) is shaded
in every panel, one colour per state from each change to the next.
:func:`haptic_figure` returns the same figure unsaved.

Figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg
canvas (no pyplot state, no display needed) and written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from handoverkit.errors import ConfigError, InputError
from handoverkit.mechanics import RigidObject
from handoverkit.metrics import (
    EPS_ALPHA,
    ROLES,
    SIGNAL_F_INT_HAT,
    party_kinds,
    passing_phase,
    robot_roles,
    sensed_load_share_series,
    sensed_role,
    truth_split_series,
)
from handoverkit.recording import atomic_write
from handoverkit.trial import Trial

_ROLE_COLORS = {"giver": "#1f77b4", "receiver": "#d62728"}
_SHADE_COLOR, _SHADE_ALPHA = "0.85", 0.6  # the passing-phase strips: light grey
PASSING_GID = "passing-phase"
"""``gid`` of the shaded passing-phase strips in every panel (one collection per panel)."""


def _role_label(role: str, kinds: dict[str, str]) -> str:
    kind = kinds.get(role)
    return f"{role} ({kind})" if kind else role


def _strips(
    ax: Axes,
    spans: list[tuple[float, float]],
    color: str,
    alpha: float,
    label: str | None,
    gid: str,
) -> None:
    """One collection of strips over the full height of ``ax``, one per ``(start, end)``."""
    verts = [[(a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)] for a, b in spans]
    strips = PolyCollection(
        verts,
        transform=ax.get_xaxis_transform(),
        facecolor=color,
        alpha=alpha,
        linewidth=0,
        label=label,
        zorder=0,
    )
    strips.set_gid(gid)
    ax.add_collection(strips, autolim=False)


def _shade_spans(ax: Axes, spans: np.ndarray, label: str | None) -> None:
    """Grey strips over the full height of ``ax`` for each ``[start, end)`` row of ``spans``."""
    if len(spans) == 0:
        return
    rows = [(float(a), float(b)) for a, b in spans.tolist()]
    _strips(ax, rows, _SHADE_COLOR, _SHADE_ALPHA, label, PASSING_GID)


def _scalar(trial: Trial, topic: str) -> tuple[np.ndarray, np.ndarray] | None:
    if topic not in trial or len(trial.series(topic)) == 0:
        return None
    s = trial.series(topic)
    if isinstance(s.values, list):
        return None
    return s.t, np.asarray(s.values, dtype=float)[:, 0]


def _speed(trial: Trial, role: str) -> tuple[np.ndarray, np.ndarray] | None:
    topic = f"/{role}/ee/twist"
    if topic not in trial or len(trial.series(topic)) == 0:
        return None
    s = trial.series(topic)
    return s.t, np.linalg.norm(np.asarray(s.values, dtype=float)[:, :3], axis=1)


def _title(meta: dict[str, Any], metrics: dict[str, Any] | None) -> str:
    controller = meta.get("controller", "?")
    parts = [
        str(meta.get("scenario", "?")),
        "no controller (two people)" if controller is None else f"controller {controller}",
        f"object {meta.get('object', '?')}",
        f"seed {meta.get('seed', '?')}",
    ]
    title = "  |  ".join(parts)
    if metrics:
        bits = []
        if metrics.get("failure"):
            bits.append(f"FAILED: {metrics['failure']}")
        elif metrics.get("success") is not None:
            bits.append("success" if metrics["success"] else "failed")
        if metrics.get("passing_time_s") is not None:
            span = ""
            if (
                metrics.get("passing_start_s") is not None
                and metrics.get("passing_end_s") is not None
            ):
                span = f" within {metrics['passing_start_s']:.3f}-{metrics['passing_end_s']:.3f} s"
            bits.append(f"passing {metrics['passing_time_s']:.3f} s{span}")
        if metrics.get("internal_force_mean_N") is not None:
            bits.append(f"mean |f_int| {metrics['internal_force_mean_N']:.2f} N")
        if bits:
            title += "\n" + ", ".join(bits)
    return title


def _no_data(ax: Any, what: str) -> None:
    ax.text(
        0.5,
        0.5,
        f"no {what} recorded",
        transform=ax.transAxes,
        ha="center",
        va="center",
        color="0.4",
        fontsize=9,
    )


def timeline_figure(
    trial: Trial,
    metrics: dict[str, Any] | None = None,
    *,
    eps_alpha: float = EPS_ALPHA,
    obj: RigidObject | None = None,
    dpi: int = 150,
) -> Figure:
    """The handover timeline of ``trial`` (like seed 000 Fig. 10), as an unsaved figure.

    The passing phase is shaded sample by sample as
    :func:`~handoverkit.metrics.compute_metrics` counts it (``alpha_g`` in the
    band and both hands on the object, :meth:`TruthSplit.passing_phase
    <handoverkit.metrics.TruthSplit.passing_phase>`); the strips carry the
    ``gid`` :data:`PASSING_GID`.

    Args:
        trial: the trial; optional topics that are missing are skipped.
        metrics: :func:`~handoverkit.metrics.compute_metrics` output; when
            given, the title shows the outcome and headline figures and the
            receiver's grasp and giver's release are marked.
        eps_alpha: passing-phase threshold used for the shading; give the one
            the metrics were computed with.
        obj: the object for the ground-truth split; default from meta.
        dpi: resolution; 150 for reports, 300 for print.

    Returns:
        A 7.5 x 8 in :class:`~matplotlib.figure.Figure` with an Agg canvas.

    Raises:
        ConfigError: ``dpi`` not in ``[50, 600]``.
        InputError: a malformed ``meta["parties"]``.
    """
    if not (isinstance(dpi, int | np.integer) and 50 <= dpi <= 600):
        raise ConfigError(f"plot_timeline: dpi: expected an integer in [50, 600], got {dpi!r}")
    meta = trial.meta
    kinds = party_kinds(meta)
    split = truth_split_series(trial, obj)
    sensed = sensed_load_share_series(trial)
    estimator = sensed_role(trial)
    spans = np.zeros((0, 2)) if split is None else split.passing_phase(eps_alpha).spans()

    fig = Figure(figsize=(7.5, 8.0), dpi=int(dpi), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    ax_a, ax_f, ax_v, ax_g = axes
    for ax in axes:
        _shade_spans(ax, spans, "passing phase" if ax is ax_a else None)
        ax.grid(True, lw=0.4, color="0.9")

    # Load share.
    if split is not None:
        ax_a.plot(split.t, split.alpha_g, color="k", lw=1.4, label=r"$\alpha_g$ (ground truth)")
    if sensed is not None:
        ax_a.plot(
            sensed[0],
            sensed[1],
            color="C2",
            lw=1.2,
            ls="--",
            label=rf"$\hat\alpha_g$ ({estimator} robot F/T)",
        )
    if split is None and sensed is None:
        _no_data(ax_a, "load share")
    for level in (eps_alpha, 1.0 - eps_alpha):
        ax_a.axhline(level, color="0.5", lw=0.6, ls=":")
    ax_a.set_ylim(-0.05, 1.05)
    ax_a.set_ylabel(r"load share $\alpha_g$ [-]")

    # Internal force.
    if split is not None:
        ax_f.plot(
            split.t,
            np.linalg.norm(split.u_int[:, :3], axis=1),
            color="k",
            lw=1.2,
            label=r"$\|f_{int}\|$ (ground truth)",
        )
    f_hat = None if estimator is None else _scalar(trial, f"/{estimator}/signal/{SIGNAL_F_INT_HAT}")
    if f_hat is not None:
        ax_f.plot(*f_hat, color="C2", lw=1.0, ls="--", label=r"$\|\hat f_{int}\|$ (robot F/T)")
    if split is None and f_hat is None:
        _no_data(ax_f, "internal force")
    ax_f.set_ylabel(r"internal force $\|f_{int}\|$ [N]")

    # Speeds and grips.
    any_v = any_g = False
    for role, color in _ROLE_COLORS.items():
        label = _role_label(role, kinds)
        v = _speed(trial, role)
        if v is not None:
            ax_v.plot(*v, color=color, lw=1.2, label=label)
            any_v = True
        sensed_grip = _scalar(trial, f"/{role}/grip/force")
        if sensed_grip is not None:
            ax_g.plot(*sensed_grip, color=color, lw=1.2, label=f"{label}, sensed")
            any_g = True
        cmd_grip = _scalar(trial, f"/{role}/grip/force_cmd")
        if cmd_grip is not None:
            ax_g.plot(*cmd_grip, color=color, lw=1.0, ls="--", label=f"{label}, command")
            any_g = True
    if not any_v:
        _no_data(ax_v, "end-effector twist")
    if not any_g:
        _no_data(ax_g, "grip force")
    ax_v.set_ylabel(r"EE speed $\|\dot p\|$ [m/s]")
    ax_g.set_ylabel("grip force [N]")
    ax_g.set_xlabel("time [s]")

    if metrics:
        for key, style, text in (
            ("receiver_grasp_time_s", "-.", "receiver grasps"),
            ("giver_release_time_s", ":", "giver releases"),
        ):
            t_event = metrics.get(key)
            if t_event is not None:
                for ax in axes:
                    ax.axvline(
                        t_event, color="0.3", lw=0.8, ls=style, label=text if ax is ax_a else None
                    )

    # Legends where a handover leaves the panel empty: alpha_g sits at 1 before the
    # handover (lower left is free), |f_int| at 0 (upper left); speeds and grips vary.
    for ax, loc in zip(axes, ("lower left", "upper left", "best", "best"), strict=True):
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(handles, labels, loc=loc, fontsize=7, framealpha=0.85)
    t_all = [trial.series(tp).t for tp in trial.topics if len(trial.series(tp))]
    if t_all:
        t0 = min(float(t[0]) for t in t_all)
        t1 = max(float(t[-1]) for t in t_all)
        if t1 > t0:
            ax_g.set_xlim(t0, t1)
    fig.suptitle(_title(meta, metrics), fontsize=9)
    return fig


def plot_timeline(
    trial: Trial,
    path: str | os.PathLike[str],
    metrics: dict[str, Any] | None = None,
    *,
    eps_alpha: float = EPS_ALPHA,
    obj: RigidObject | None = None,
    dpi: int = 150,
) -> Path:
    """Write the handover timeline of ``trial`` as a PNG (:func:`timeline_figure`).

    Args:
        trial: the trial; optional topics that are missing are skipped.
        path: output ``.png`` (its folder must exist); written atomically.
        metrics: :func:`~handoverkit.metrics.compute_metrics` output; when
            given, the title shows the outcome and headline figures and the
            receiver's grasp and giver's release are marked.
        eps_alpha: passing-phase threshold used for the shading.
        obj: the object for the ground-truth split; default from meta.
        dpi: resolution; 150 for reports, 300 for print.

    Returns:
        The path written.

    Raises:
        ConfigError: ``dpi`` not in ``[50, 600]``.
        MissingFileError: the output folder does not exist.
    """
    fig = timeline_figure(trial, metrics, eps_alpha=eps_alpha, obj=obj, dpi=dpi)
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)


def plot_load_share_estimate(
    t: np.ndarray,
    alpha_true: np.ndarray,
    alpha_hat: np.ndarray,
    f_int_true: np.ndarray,
    f_int_hat: np.ndarray,
    path: str | os.PathLike[str],
    *,
    title: str = "",
    eps_alpha: float = EPS_ALPHA,
    dpi: int = 150,
) -> Path:
    """Estimated against true load share and internal force (the synthetic demo's figure).

    Args:
        t: stamps ``(n,)``, s.
        alpha_true: true giver load share ``(n,)``; ``alpha_hat`` the estimate.
        f_int_true: true internal force norm ``(n,)``, N; ``f_int_hat`` the estimate.
        path: output ``.png``, written atomically.
        title: figure title.
        eps_alpha: passing-phase threshold for the shading (seed 000 VI-4): the
            samples of ``alpha_true`` inside the band (a synthetic stream has no
            contact flags).
        dpi: resolution.

    Raises:
        InputError: ``t`` and ``alpha_true`` differ in length, or ``t`` does
            not increase.
    """
    fig = Figure(figsize=(7.0, 4.6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax_a, ax_f = fig.subplots(2, 1, sharex=True)
    spans = passing_phase(t, alpha_true, eps_alpha).spans()
    for ax in (ax_a, ax_f):
        _shade_spans(ax, spans, "passing phase" if ax is ax_a else None)
        ax.grid(True, lw=0.3)
    ax_a.plot(t, alpha_true, color="k", lw=1.4, label=r"$\alpha_g$ (truth)")
    ax_a.plot(
        t, alpha_hat, color="#2ca02c", lw=1.2, ls="--", label=r"$\hat\alpha_g$ (F/T estimate)"
    )
    ax_a.set_ylabel("load share [-]")
    ax_a.set_ylim(-0.05, 1.1)
    ax_f.plot(t, f_int_true, color="k", lw=1.4, label=r"$\|f_{int}\|$ (truth)")
    ax_f.plot(t, f_int_hat, color="#2ca02c", lw=1.0, ls="--", label="estimate")
    ax_f.set_ylabel("internal force [N]")
    ax_f.set_xlabel("time [s]")
    for ax in (ax_a, ax_f):
        ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    if title:
        fig.suptitle(title, fontsize=9)
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)


# --------------------------------------------------------------------------- haptic figure

FSM_GID = "fsm-state"
"""``gid`` of the controller-state shading of :func:`haptic_figure`.

One :class:`~matplotlib.collections.PolyCollection` per state and panel,
labelled with the state's name; each path is one ``[start, end)`` span.
"""

FSM_TRANSITION_GID = "fsm-transition"
"""``gid`` of the thin vertical lines of :func:`haptic_figure` at each state change."""

SIGNAL_F_Z = "f_z_N"
"""Robot signal: world-z force the object exerts on the fingertips, N (seed 004 eq. 17-19)."""

SIGNAL_F_PULL = "f_pull_N"
"""Robot signal: force along the pulling direction, N (seed 004 eq. 19)."""

SIGNAL_SHARING_LEVEL = "sharing_level_N"
"""Robot signal: the sharing threshold ``nu_s f_z,i``, N (seed 004 eq. 17); NaN until known."""

SIGNAL_ABORT_LEVEL = "abort_level_N"
"""Robot signal: the abort threshold ``nu_w f_z,i``, N (seed 004 eq. 18); NaN until known."""

SIGNAL_PHI_Z = "phi_z_N"
"""Robot signal: the lift threshold ``phi_z`` on ``f_z``, N (seed 004 eq. 19)."""

SIGNAL_PHI_P = "phi_p_N"
"""Robot signal: the pull threshold ``phi_p`` on ``f_pull``, N (seed 004 eq. 19)."""

SIGNAL_F_N_LS = "f_n_ls_N"
"""Robot signal: the static limit-surface grasp force ``f_nLS``, N (seed 004 eq. 3)."""

WRENCH_COLUMNS = ("f_n", "f_t1", "f_t2", "tau_n", "tau_1", "tau_2")
"""The columns of each fingertip in ``/<role>/finger/wrench``, N and N m (pad frame)."""

_NO_STATE = ("", "-")
"""Phase values that name no state (a party that reports none): left unshaded."""

# A light qualitative palette (ColorBrewer Set3): every known state keeps its
# colour from trial to trial; other states take the spare ones in the order
# they first appear.
_STATE_COLORS = {
    "cue_wait": "#d9d9d9",
    "calibrate": "#d9d9d9",
    "init": "#bebada",
    "approach": "#80b1d3",
    "wait": "#ffed6f",
    "sharing": "#b3de69",
    "release": "#fb8072",
    "retract": "#fccde5",
    "grasp": "#fdb462",
    "close": "#fdb462",
    "move_back": "#8dd3c7",
    "take": "#8dd3c7",
    "place": "#bc80bd",
    "pick": "#e5c494",
    "hold": "#a6cee3",
}
_SPARE_STATE_COLORS = ("#ccebc5", "#ffffb3", "#cab2d6", "#fdbf6f", "#b2df8a", "#b3b3b3")
_STATE_ALPHA = 0.45
# Fingertips (Okabe-Ito, colour-blind safe); the grasp-force and cue lines use
# black, grey, purple and brown so they never read as a finger.
_FINGER_COLORS = ("#D55E00", "#0072B2", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")


def _check_dpi(where: str, dpi: object) -> int:
    if not (isinstance(dpi, int | np.integer) and 50 <= dpi <= 600):
        raise ConfigError(f"{where}: dpi: expected an integer in [50, 600], got {dpi!r}")
    return int(dpi)


def _has_samples(trial: Trial, topic: str) -> bool:
    return topic in trial and len(trial.series(topic)) > 0


def _trial_span(trial: Trial) -> tuple[float, float] | None:
    """First and last stamp over every topic, s; ``None`` for an empty trial."""
    stamps = [trial.series(tp).t for tp in trial.topics if len(trial.series(tp))]
    if not stamps:
        return None
    return min(float(t[0]) for t in stamps), max(float(t[-1]) for t in stamps)


def _tactile_role(trial: Trial, role: object) -> str:
    """The robot role whose fingertip wrenches to plot (see :func:`haptic_figure`)."""
    if role is not None:
        role = getattr(role, "value", role)
        if role not in ROLES:
            raise ConfigError(
                f"haptic_figure: role: expected one of {list(ROLES)} or None, got {role!r}"
            )
        topic = f"/{role}/finger/wrench"
        if not _has_samples(trial, topic):
            raise InputError(
                f"haptic_figure: the {role} has no tactile data: topic {topic!r} is missing "
                "or empty (only robots with tactile fingertips record it)"
            )
        return str(role)
    robots = robot_roles(trial.meta)
    candidates = robots if robots else ROLES
    for r in candidates:
        if _has_samples(trial, f"/{r}/finger/wrench"):
            return r
    who = f"the trial's robots {list(robots)}" if robots else "no party (the meta names no robot)"
    raise InputError(
        f"haptic_figure: no robot with tactile data: {who} recorded "
        f"'/<role>/finger/wrench' ({len(WRENCH_COLUMNS)} columns per fingertip)"
    )


def _finger_wrenches(trial: Trial, role: str) -> tuple[np.ndarray, np.ndarray]:
    """Stamps ``(n,)`` and fingertip wrenches ``(n, n_fingers, 6)`` of ``role``."""
    topic = f"/{role}/finger/wrench"
    s = trial.series(topic)
    if isinstance(s.values, list):
        raise InputError(f"haptic_figure: {topic!r}: expected numbers, got a text topic")
    w = np.asarray(s.values, dtype=float)
    k = w.shape[1]
    if k == 0 or k % len(WRENCH_COLUMNS):
        raise InputError(
            f"haptic_figure: {topic!r}: expected 6 n_fingers columns "
            f"({', '.join(WRENCH_COLUMNS)} per fingertip, finger after finger), got {k}"
        )
    return s.t, w.reshape(w.shape[0], k // len(WRENCH_COLUMNS), len(WRENCH_COLUMNS))


def phase_spans(trial: Trial, role: str) -> list[tuple[str, float, float]]:
    """The controller's states of ``role`` as ``(state, start_s, end_s)``, in time order.

    ``/<role>/phase`` is recorded on change; each state lasts from its change
    to the next change, the last one to the end of the trial (the latest
    stamp of any topic). Repeated values merge into one span; ``"-"`` (a
    party that names no state) ends the state before it and is not returned.

    Args:
        trial: the trial.
        role: ``"giver"`` or ``"receiver"``.

    Returns:
        The spans; ``[]`` without a phase topic.

    Raises:
        InputError: ``/<role>/phase`` holds numbers instead of text.
    """
    topic = f"/{role}/phase"
    if not _has_samples(trial, topic):
        return []
    s = trial.series(topic)
    if not isinstance(s.values, list):
        raise InputError(f"phase_spans: {topic!r}: expected a text topic, got numbers")
    span = _trial_span(trial)
    assert span is not None  # the phase topic has samples
    t_end = span[1]
    starts: list[tuple[str, float]] = []
    for t, state in zip(s.t.tolist(), s.values, strict=True):
        if not starts or state != starts[-1][0]:
            starts.append((str(state), float(t)))
    out = []
    for i, (state, t0) in enumerate(starts):
        t1 = starts[i + 1][1] if i + 1 < len(starts) else t_end
        if state not in _NO_STATE and t1 > t0:
            out.append((state, t0, t1))
    return out


def _state_colors(states: list[str]) -> dict[str, str]:
    """State -> colour, in order of first appearance: its own if it has one and it is free."""
    colors: dict[str, str] = {}
    spare = 0
    for state in states:
        if state in colors:
            continue
        own = _STATE_COLORS.get(state)
        if own is not None and own not in colors.values():
            colors[state] = own
        else:
            colors[state] = _SPARE_STATE_COLORS[spare % len(_SPARE_STATE_COLORS)]
            spare += 1
    return colors


def _shade_states(
    ax: Axes, spans: list[tuple[str, float, float]], colors: dict[str, str], changes: list[float]
) -> None:
    """One collection per state (``gid`` :data:`FSM_GID`), then a line at each change."""
    for state, color in colors.items():
        rows = [(a, b) for s, a, b in spans if s == state]
        _strips(ax, rows, color, _STATE_ALPHA, state, FSM_GID)
    for t in changes:
        ax.axvline(t, color="0.45", lw=0.5, zorder=0.5, gid=FSM_TRANSITION_GID)


def _legend_right(ax: Axes) -> None:
    """A legend of the panel's labelled lines, outside the plot on the right."""
    lines = [ln for ln in ax.get_lines() if not str(ln.get_label()).startswith("_")]
    if lines:
        ax.legend(
            handles=lines,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            borderaxespad=0.0,
            fontsize=7,
            frameon=False,
        )


def haptic_figure(trial: Trial, role: str | None = None, *, dpi: int = 150) -> Figure:
    """The forces a tactile robot exchanged (like seed 004 Fig. 8-9), as an unsaved figure.

    Panels over a shared time axis, each fingertip in its own colour:

    1. normal force ``f_n`` per fingertip, N;
    2. tangential force ``f_t = hypot(f_t1, f_t2)`` per fingertip, N;
    3. torsional moment ``tau_n`` per fingertip, mN m;
    4. grasp force, N: ``/<role>/grip/force_cmd`` (the controller's command),
       ``/<role>/grip/force_accepted`` (what the 50 Hz gripper holds, drawn as
       steps), ``/<role>/grip/force`` (sensed) and the signal
       ``/<role>/signal/f_n_ls_N`` (``f_nLS``, eq. 3), each if recorded;
    5. the haptic cues, N, only when any is recorded: signals ``f_z_N``
       (``f_z^w``, negative while the robot carries the weight) and
       ``f_pull_N``, with their thresholds dashed: ``sharing_level_N``
       (``nu_s f_z,i``, eq. 17), ``abort_level_N`` (``nu_w f_z,i``, eq. 18),
       ``phi_z_N`` and ``phi_p_N`` (eq. 19). Levels are NaN until known;
       only their finite stretches show, and a signal never finite is left
       out (as is a missing topic).

    Fingertip wrenches come from ``/<role>/finger/wrench`` (``6 n_fingers``
    columns, :data:`WRENCH_COLUMNS` per fingertip). The controller's states
    (:func:`phase_spans` of ``/<role>/phase``) shade every panel, one colour
    per state (collections with ``gid`` :data:`FSM_GID`, labelled by state),
    with a thin line at each change (``gid`` :data:`FSM_TRANSITION_GID`) and
    the states' legend above the first panel.

    Args:
        trial: the trial; optional topics that are missing are skipped.
        role: the robot whose fingertips to plot, ``"giver"`` or
            ``"receiver"``; default the trial's robot (the first robot with
            tactile data, from ``meta["parties"]`` or ``meta["robot_role"]``).
        dpi: resolution; 150 for reports, 300 for print.

    Returns:
        An 8 in wide :class:`~matplotlib.figure.Figure` (1.75 in per panel)
        with an Agg canvas.

    Raises:
        ConfigError: ``dpi`` not in ``[50, 600]``, or ``role`` not a role.
        InputError: no robot with tactile data (``role``'s
            ``/<role>/finger/wrench`` missing or empty), a wrench topic whose
            width is not a multiple of 6, a numeric phase topic, or a
            malformed ``meta["parties"]``.
    """
    dpi = _check_dpi("haptic_figure", dpi)
    role = _tactile_role(trial, role)
    t_w, w = _finger_wrenches(trial, role)
    n_fingers = w.shape[1]

    def signal(name: str) -> tuple[np.ndarray, np.ndarray] | None:
        return _scalar(trial, f"/{role}/signal/{name}")

    cue_names = (
        SIGNAL_F_Z,
        SIGNAL_F_PULL,
        SIGNAL_SHARING_LEVEL,
        SIGNAL_ABORT_LEVEL,
        SIGNAL_PHI_Z,
        SIGNAL_PHI_P,
    )
    cues = {name: signal(name) for name in cue_names}
    has_cues = any(v is not None for v in cues.values())
    n_panels = 5 if has_cues else 4

    fig = Figure(figsize=(8.0, 1.75 * n_panels + 1.0), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    axes = list(fig.subplots(n_panels, 1, sharex=True))
    colors = _shade_phases(axes, trial, role)

    # Fingertip wrenches: f_n, |f_t|, tau_n (mN m).
    ax_n, ax_t, ax_tau, ax_g = axes[:4]
    f_t = np.hypot(w[:, :, 1], w[:, :, 2])
    for i in range(n_fingers):
        color = _FINGER_COLORS[i % len(_FINGER_COLORS)]
        label = f"fingertip {i + 1}"
        ax_n.plot(t_w, w[:, i, 0], color=color, lw=1.1, label=label)
        ax_t.plot(t_w, f_t[:, i], color=color, lw=1.1, label=label)
        ax_tau.plot(t_w, 1e3 * w[:, i, 3], color=color, lw=1.1, label=label)
    ax_tau.axhline(0.0, color="0.6", lw=0.5, zorder=0.6)
    ax_n.set_ylabel("normal force\n$f_n$ [N]")
    ax_t.set_ylabel("tangential force\n$f_t$ [N]")
    ax_tau.set_ylabel("torsional moment\n$\\tau_n$ [mN m]")

    # Grasp force: the sensed line lowest, so the command and what the gripper held show on it.
    grip = (
        ("grip/force_cmd", "command", {"color": "0.4", "ls": "--", "lw": 1.0, "zorder": 2.4}),
        (
            "grip/force_accepted",
            "accepted (50 Hz)",
            {"color": "#7B3294", "lw": 1.0, "drawstyle": "steps-post", "zorder": 2.2},
        ),
        ("grip/force", "sensed", {"color": "k", "lw": 1.2}),
        (
            f"signal/{SIGNAL_F_N_LS}",
            "$f_{nLS}$ (static)",
            {"color": "#A6761D", "ls": ":", "lw": 1.3},
        ),
    )
    any_grip = False
    for topic, label, style in grip:
        data = _scalar(trial, f"/{role}/{topic}")
        if data is not None and np.any(np.isfinite(data[1])):
            ax_g.plot(*data, label=label, **style)
            any_grip = True
    if not any_grip:
        _no_data(ax_g, "grasp force")
    ax_g.set_ylabel("grasp force\n[N]")

    # Haptic cues (eq. 17-19) and their thresholds.
    if has_cues:
        ax_c = axes[4]
        z_color, p_color = "k", "#7B3294"
        cue_styles = (
            (SIGNAL_F_Z, "$f_z^w$", {"color": z_color, "lw": 1.2}),
            (SIGNAL_F_PULL, "$f_{pull}$", {"color": p_color, "lw": 1.1}),
            (
                SIGNAL_SHARING_LEVEL,
                "$\\nu_s f_{z,i}$ (sharing)",
                {"color": z_color, "lw": 0.9, "ls": (0, (5, 2))},
            ),
            (
                SIGNAL_ABORT_LEVEL,
                "$\\nu_w f_{z,i}$ (abort)",
                {"color": z_color, "lw": 0.9, "ls": (0, (2, 2))},
            ),
            (SIGNAL_PHI_Z, "$\\phi_z$", {"color": z_color, "lw": 0.9, "ls": (0, (7, 2, 1, 2))}),
            (SIGNAL_PHI_P, "$\\phi_p$", {"color": p_color, "lw": 0.9, "ls": (0, (5, 2))}),
        )
        any_cue = False
        for name, label, style in cue_styles:
            data = cues[name]
            if data is not None and np.any(np.isfinite(data[1])):  # a level never known: left out
                ax_c.plot(*data, label=label, **style)
                any_cue = True
        if not any_cue:
            _no_data(ax_c, "finite haptic cue")
        ax_c.axhline(0.0, color="0.6", lw=0.5, zorder=0.6)
        ax_c.set_ylabel("haptic cues\n[N]")
    axes[-1].set_xlabel("time [s]")

    # Legends outside the data: the states above the first panel, the lines on the right.
    _state_legend(ax_n, colors)
    for ax in (ax_n, *axes[3:]):
        _legend_right(ax)
    span = _trial_span(trial)
    if span is not None and span[1] > span[0]:
        axes[-1].set_xlim(*span)

    meta = trial.meta
    kinds = party_kinds(meta)
    bits = [f"{role} {kinds.get(role, 'robot')}, {n_fingers} tactile fingertips"]
    if meta.get("human_profile") is not None:
        bits.append(f"human profile {meta['human_profile']}")
    if meta.get("end_reason") is not None:
        bits.append(f"end: {meta['end_reason']}")
    fig.suptitle(_title(meta, None) + "\n" + "  |  ".join(bits), fontsize=9)
    return fig


def _shade_phases(axes: list[Axes], trial: Trial, role: str) -> dict[str, Any]:
    """Shade every panel by ``role``'s controller state and grid it; the states' colours."""
    spans = phase_spans(trial, role)
    colors = _state_colors([s for s, _, _ in spans])
    changes = sorted({a for _, a, _ in spans} | {b for _, _, b in spans[:-1]})
    for ax in axes:
        _shade_states(ax, spans, colors, changes)
        ax.grid(True, lw=0.4, color="0.9")
    return colors


def _state_legend(ax: Axes, colors: dict[str, Any]) -> None:
    """The controller states' colours as a legend above ``ax`` (the first panel)."""
    if not colors:
        return
    handles = [Patch(facecolor=c, alpha=_STATE_ALPHA, label=s) for s, c in colors.items()]
    states = ax.legend(
        handles=handles,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.02),
        ncol=min(len(handles), 7),
        fontsize=7,
        frameon=False,
        borderaxespad=0.0,
        title="controller state",
        title_fontsize=7,
        alignment="left",
    )
    ax.add_artist(states)
    states.set_clip_on(False)  # else the layout ignores it as clipped to the axes


def _save_png(fig: Figure, path: str | os.PathLike[str], dpi: int) -> Path:
    """Write ``fig`` as a PNG atomically (complete or not at all)."""
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)


def plot_haptic(
    trial: Trial,
    path: str | os.PathLike[str],
    role: str | None = None,
    *,
    dpi: int = 150,
) -> Path:
    """Write the exchanged forces of ``trial``'s tactile robot as a PNG (:func:`haptic_figure`).

    Args:
        trial: the trial; optional topics that are missing are skipped.
        path: output ``.png`` (its folder must exist); written atomically,
            so it appears complete or not at all.
        role: the robot, ``"giver"`` or ``"receiver"``; default the trial's.
        dpi: resolution; 150 for reports, 300 for print.

    Returns:
        The path written.

    Raises:
        ConfigError: ``dpi`` not in ``[50, 600]``, or ``role`` not a role.
        InputError: no robot with tactile data (see :func:`haptic_figure`).
        MissingFileError: the output folder does not exist.
    """
    return _save_png(haptic_figure(trial, role, dpi=dpi), path, dpi)


def _vs_role(trial: Trial, role: object) -> str:
    if role is not None:
        if role not in ("giver", "receiver"):
            raise ConfigError(
                f"visual_servo_figure.role: expected 'giver' or 'receiver', got {role!r}"
            )
        return str(role)
    for r in ("receiver", "giver"):
        if _has_samples(trial, f"/{r}/signal/vs_error_m"):
            return r
    raise InputError(
        "visual_servo_figure: the trial has no visual-servo signals (/<role>/signal/vs_error_m); "
        "run h2r with the haptic-fsm controller and --vision"
    )


def visual_servo_figure(
    trial: Trial, role: str | None = None, *, eps_vs_m: float | None = None, dpi: int = 150
) -> Figure:
    """The visual servo of a trial like seed 004 Fig. 6, as an unsaved figure.

    Panels over a shared time axis, shaded by the controller's state:

    1. the feature error norm ``|e| = |s - s*|`` (eq. 15), mm, with
       ``eps_vs`` dashed when given;
    2. the translational velocity norms of the camera twist's two parts:
       closed loop ``|v_cl|`` (eq. 15) and disturbance compensation
       ``|v_d_hat|`` (eq. 14, the EKF's estimate of the object's motion), m/s;
    3. the same for the angular velocity, rad/s.

    The signals are per camera frame, held between frames (steps).

    Raises:
        ConfigError: a bad ``dpi`` or ``role``.
        InputError: no visual-servo signals in the trial.
    """
    dpi = _check_dpi("visual_servo_figure", dpi)
    role = _vs_role(trial, role)

    def signal(name: str) -> tuple[np.ndarray, np.ndarray] | None:
        return _scalar(trial, f"/{role}/signal/{name}")

    fig = Figure(figsize=(8.0, 6.2), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    axes = list(fig.subplots(3, 1, sharex=True))
    colors = _shade_phases(axes, trial, role)
    ax_e, ax_v, ax_w = axes
    err = signal("vs_error_m")
    if err is not None and np.any(np.isfinite(err[1])):
        ax_e.plot(err[0], 1e3 * err[1], color="k", lw=1.2, drawstyle="steps-post", label="$|e|$")
    else:
        _no_data(ax_e, "feature error")
    if eps_vs_m is not None:
        ax_e.axhline(1e3 * eps_vs_m, color="#D95F02", lw=0.9, ls="--", label="$\\epsilon_{vs}$")
    ax_e.set_ylabel("feature error\n$|e|$ [mm]")
    for ax, (cl, dist), unit, sym in (
        (ax_v, ("vs_v_cl_mps", "vs_v_d_mps"), "m/s", "v"),
        (ax_w, ("vs_w_cl_radps", "vs_w_d_radps"), "rad/s", "\\omega"),
    ):
        drawn = False
        for name, label, color in (
            (cl, f"$|{sym}_{{cl}}|$ closed loop", "#1B9E77"),
            (dist, f"$|\\hat{{{sym}}}_d|$ disturbance (EKF)", "#7570B3"),
        ):
            data = signal(name)
            if data is not None and np.any(np.isfinite(data[1])):
                ax.plot(*data, color=color, lw=1.1, drawstyle="steps-post", label=label)
                drawn = True
        if not drawn:
            _no_data(ax, "servo velocity")
        ax.set_ylabel(f"{'translational' if sym == 'v' else 'rotational'}\n[{unit}]")
    axes[-1].set_xlabel("time [s]")
    _state_legend(ax_e, colors)
    for ax in axes:
        _legend_right(ax)
    if err is not None:
        finite = np.isfinite(err[1])
        if np.any(finite):
            t0, t1 = float(err[0][finite][0]), float(err[0][finite][-1])
            pad = 0.05 * max(t1 - t0, 0.1)
            axes[-1].set_xlim(t0 - pad, t1 + pad)
    meta = trial.meta
    bits = [f"{role} visual servo"]
    if meta.get("human_profile") is not None:
        bits.append(f"human profile {meta['human_profile']}")
    fig.suptitle(_title(meta, None) + "\n" + "  |  ".join(bits), fontsize=9)
    return fig


def plot_visual_servo(
    trial: Trial,
    path: str | os.PathLike[str],
    role: str | None = None,
    *,
    eps_vs_m: float | None = None,
    dpi: int = 150,
) -> Path:
    """Write :func:`visual_servo_figure` of ``trial`` as a PNG (atomically); returns the path."""
    return _save_png(visual_servo_figure(trial, role, eps_vs_m=eps_vs_m, dpi=dpi), path, dpi)
