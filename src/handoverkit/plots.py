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

from handoverkit.errors import ConfigError
from handoverkit.mechanics import RigidObject
from handoverkit.metrics import (
    EPS_ALPHA,
    SIGNAL_F_INT_HAT,
    party_kinds,
    passing_phase,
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


def _shade_spans(ax: Axes, spans: np.ndarray, label: str | None) -> None:
    """Grey strips over the full height of ``ax`` for each ``[start, end)`` row of ``spans``."""
    if len(spans) == 0:
        return
    verts = [[(a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)] for a, b in spans.tolist()]
    strips = PolyCollection(
        verts,
        transform=ax.get_xaxis_transform(),
        facecolor=_SHADE_COLOR,
        alpha=_SHADE_ALPHA,
        linewidth=0,
        label=label,
        zorder=0,
    )
    strips.set_gid(PASSING_GID)
    ax.add_collection(strips, autolim=False)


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
