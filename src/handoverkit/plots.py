"""Figures of a trial: the handover timeline of seed 000 Fig. 10.

:func:`plot_timeline` stacks four panels over a shared time axis: the giver's
load share ``alpha_g`` (ground truth, and the robot's estimate dashed), the
internal force norm ``|f_int|`` (eq. 2), the end-effector speed of both
parties, and their grip forces (sensed solid, commanded dashed), with the
passing phase (``eps < alpha_g < 1 - eps``, seed 000 VI-4) shaded in every
panel. Topics that a trial lacks are left out of their panel (a panel with no
data says so), never faked.

Figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg
canvas (no pyplot state, no display needed) and written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from handoverkit.errors import ConfigError
from handoverkit.mechanics import RigidObject
from handoverkit.metrics import (
    EPS_ALPHA,
    SIGNAL_F_INT_HAT,
    passing_interval,
    robot_role_of,
    sensed_load_share_series,
    truth_split_series,
)
from handoverkit.recording import atomic_write
from handoverkit.trial import Trial

_ROLE_COLORS = {"giver": "#1f77b4", "receiver": "#d62728"}
_SHADE = {"color": "0.85", "alpha": 0.6, "lw": 0}


def _role_label(role: str, robot_role: str | None) -> str:
    if robot_role in ("giver", "receiver"):
        who = "robot" if role == robot_role else "partner"
        return f"{role} ({who})"
    return role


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
    parts = [
        str(meta.get("scenario", "?")),
        f"controller {meta.get('controller', '?')}",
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
            bits.append(f"passing {metrics['passing_time_s']:.3f} s")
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


def plot_timeline(
    trial: Trial,
    path: str | os.PathLike[str],
    metrics: dict[str, Any] | None = None,
    *,
    eps_alpha: float = EPS_ALPHA,
    obj: RigidObject | None = None,
    dpi: int = 150,
) -> Path:
    """Write the handover timeline of ``trial`` as a PNG (like seed 000 Fig. 10).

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
    if not (isinstance(dpi, int | np.integer) and 50 <= dpi <= 600):
        raise ConfigError(f"plot_timeline: dpi: expected an integer in [50, 600], got {dpi!r}")
    meta = trial.meta
    robot_role = robot_role_of(meta)
    split = truth_split_series(trial, obj)
    sensed = sensed_load_share_series(trial)
    window = None if split is None else passing_interval(split.t, split.alpha_g, eps_alpha)

    fig = Figure(figsize=(7.5, 8.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    ax_a, ax_f, ax_v, ax_g = axes
    for ax in axes:
        if window is not None:
            ax.axvspan(
                window[0], window[1], **_SHADE, label="passing phase" if ax is ax_a else None
            )
        ax.grid(True, lw=0.4, color="0.9")

    # Load share.
    if split is not None:
        ax_a.plot(split.t, split.alpha_g, color="k", lw=1.4, label=r"$\alpha_g$ (ground truth)")
    if sensed is not None:
        ax_a.plot(
            sensed[0], sensed[1], color="C2", lw=1.2, ls="--", label=r"$\hat\alpha_g$ (robot F/T)"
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
    f_hat = (
        None if robot_role is None else _scalar(trial, f"/{robot_role}/signal/{SIGNAL_F_INT_HAT}")
    )
    if f_hat is not None:
        ax_f.plot(*f_hat, color="C2", lw=1.0, ls="--", label=r"$\|\hat f_{int}\|$ (robot F/T)")
    if split is None and f_hat is None:
        _no_data(ax_f, "internal force")
    ax_f.set_ylabel(r"internal force $\|f_{int}\|$ [N]")

    # Speeds and grips.
    any_v = any_g = False
    for role, color in _ROLE_COLORS.items():
        label = _role_label(role, robot_role)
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

    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(handles, labels, loc="upper right", fontsize=7, framealpha=0.85)
    t_all = [trial.series(tp).t for tp in trial.topics if len(trial.series(tp))]
    if t_all:
        t0 = min(float(t[0]) for t in t_all)
        t1 = max(float(t[-1]) for t in t_all)
        if t1 > t0:
            ax_g.set_xlim(t0, t1)
    fig.suptitle(_title(meta, metrics), fontsize=9)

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
        eps_alpha: passing-phase threshold for the shading (seed 000 VI-4).
        dpi: resolution.
    """
    fig = Figure(figsize=(7.0, 4.6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax_a, ax_f = fig.subplots(2, 1, sharex=True)
    window = passing_interval(t, alpha_true, eps_alpha)
    for ax in (ax_a, ax_f):
        if window is not None:
            ax.axvspan(*window, **_SHADE, label="passing phase" if ax is ax_a else None)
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
