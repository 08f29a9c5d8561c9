"""Seed 001's comparison: Demo, Base, S1 and S2 on the r2r hammer handover (Table 2, Fig. 5, 7).

``handoverkit bench r2r`` runs these rows (:func:`handoverkit.bench.run_bench`
with :attr:`~handoverkit.bench.BenchConfig.policies`):

- ``demo``: the ``r2r-demo`` controller, the scripted slow demonstration
  (seed 001 Table 1: 9.6 s, ``t_r`` 6.834 s, ``t_g`` 7.639 s).
- ``base``: the packaged demonstration policy accelerated to the ``s1`` row's
  speed factor, its hands triggered as in the demonstration
  (:func:`~handoverkit.learning.policy.base_policy`).
- ``s1``, ``s2``: policies learned with ``handoverkit learn r2r --strategy
  S1|S2``; by default the ones shipped in the package
  (:data:`PACKAGED_POLICIES`, learned with seed 0 by this version), or any
  file given instead.

Every row is scored as in Table 2 by :func:`table2_metrics`: ``t_total``
(the metrics' ``total_time_s``), ``t_r`` and ``t_g`` (the measured grasp and
release after "go"), the eq. 18 cost with the packaged references
(:func:`packaged_references`, from the seed-0 demonstration, so that it
scores 0.65 as in Table 2) and its wrench term. The figures are
:func:`plot_hand_x` (Fig. 5) and :func:`plot_external_force` (Fig. 7), drawn
from the first trial of each row.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from handoverkit.errors import ConfigError, FileFormatError, MissingFileError
from handoverkit.learning.cost import (
    CostReferences,
    external_wrench,
    rollout_cost,
)
from handoverkit.trial import Trial

__all__ = [
    "BENCH_OVERRIDES",
    "PACKAGED_POLICIES",
    "POLICY_ROWS",
    "REFERENCES_FILE",
    "SEED_TABLE2",
    "PolicyRow",
    "external_force",
    "hand_x",
    "packaged_policy",
    "packaged_references",
    "parse_policy_choices",
    "plot_external_force",
    "plot_hand_x",
    "resolve_policies",
    "table2",
    "table2_metrics",
]

POLICY_ROWS = ("demo", "base", "s1", "s2")
"""The rows of seed 001 Table 2, in its order."""

PACKAGED_POLICIES = {"s1": "r2r_s1_policy.json", "s2": "r2r_s2_policy.json"}
"""The learned policies shipped under ``handoverkit/data/`` (``learn r2r --seed 0``)."""

REFERENCES_FILE = "r2r_cost_references.json"
"""The eq. 18 references under ``handoverkit/data/`` (the seed-0 demonstration's)."""

SEED_TABLE2: dict[str, dict[str, float]] = {
    "demo": {"t_total_s": 9.604, "t_r_s": 6.834, "t_g_s": 7.639, "cost_total": 0.65,
             "cost_wrench": 0.2},
    "base": {"t_total_s": 3.876, "t_r_s": 2.288, "t_g_s": 3.076, "cost_total": 0.3946,
             "cost_wrench": 0.1759},
    "s1": {"t_total_s": 3.511, "t_r_s": 1.711, "t_g_s": 2.336, "cost_total": 0.3988,
           "cost_wrench": 0.1814},
    "s2": {"t_total_s": 2.957, "t_r_s": 0.957, "t_g_s": 1.088, "cost_total": 0.3559,
           "cost_wrench": 0.2007},
}  # fmt: skip
"""Seed 001 Table 2 as published (real dual-arm robot), for comparison only."""

BENCH_OVERRIDES: dict[str, Any] = {"object": "hammer", "timeout_s": 12.0}
"""What a policy bench's trials run with unless its config says otherwise: the learning's
roll-out (:class:`~handoverkit.learning.handover.LearnConfig`: the hammer, 12 s)."""

_ROLES = ("giver", "receiver")


def _data_text(name: str) -> str:
    res = resources.files("handoverkit").joinpath("data", name)
    try:
        return res.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissingFileError(
            f"the packaged file handoverkit/data/{name} is missing from this installation"
        ) from None


@functools.cache
def packaged_references() -> CostReferences:
    """The eq. 18 references of the packaged policies (:data:`REFERENCES_FILE`)."""
    try:
        return CostReferences.from_dict(json.loads(_data_text(REFERENCES_FILE)))
    except (ValueError, ConfigError) as exc:
        raise FileFormatError(f"handoverkit/data/{REFERENCES_FILE}: {exc}") from None


def packaged_policy(label: str) -> Any:
    """The packaged learned policy of row ``label`` (``"s1"`` or ``"s2"``)."""
    from handoverkit.controllers.dmp_policy import _policy_from_text

    name = PACKAGED_POLICIES.get(label)
    if name is None:
        raise ConfigError(
            f"packaged_policy: no packaged policy {label!r}; there are {sorted(PACKAGED_POLICIES)}"
        )
    return _policy_from_text(_data_text(name), f"handoverkit/data/{name}")


@dataclass(frozen=True)
class PolicyRow:
    """What one row of the comparison runs.

    Attributes:
        label: the row (``demo``, ``base``, ``s1``, ``s2`` or a user's name).
        controller: ``"r2r-demo"`` or ``"dmp-policy"``.
        policy_file: the ``dmp-policy`` policy file (``None`` for ``demo``).
        s_f: the row's speed factor (the demonstration's is 1).
        digest: SHA-256 of the policy file's text (``""`` for ``demo``).
    """

    label: str
    controller: str
    policy_file: str | None
    s_f: float
    digest: str

    def controller_params(self) -> dict[str, Any]:
        return {} if self.policy_file is None else {"policy": self.policy_file}


def resolve_policies(
    choices: Mapping[str, str | os.PathLike[str] | None], folder: str | os.PathLike[str]
) -> dict[str, PolicyRow]:
    """The rows of ``choices`` (label -> policy file, or ``None`` for the default), in order.

    Every ``dmp-policy`` row's policy is written to ``folder/<label>.json``,
    so a bench keeps what it ran. Defaults: ``demo`` runs ``r2r-demo`` (it
    takes no file); ``base`` is :func:`~handoverkit.learning.policy.base_policy`
    of the packaged demonstration policy at the ``s1`` row's speed factor
    (the packaged S1's without an ``s1`` row); ``s1`` and ``s2`` are the
    packaged learned policies; any other label needs a file.

    Raises:
        ConfigError: a file for ``demo``, no file for a label without a
            default, or a file that is missing or not a policy.
    """
    from handoverkit.controllers.dmp_policy import default_policy, load_policy, save_policy
    from handoverkit.learning.policy import base_policy

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    loaded: dict[str, Any] = {}
    for label, path in choices.items():
        if label == "demo":
            if path is not None:
                raise ConfigError(
                    "policies: 'demo' is the r2r-demo controller and takes no policy file"
                )
            continue
        try:
            if path is not None:
                loaded[label] = load_policy(path)
            elif label in PACKAGED_POLICIES:
                loaded[label] = packaged_policy(label)
            elif label != "base":
                raise ConfigError(
                    f"policies: {label!r} has no default policy; give a file ({label}=PATH)"
                )
        except (MissingFileError, FileFormatError) as exc:
            raise ConfigError(f"policies: {label!r}: {exc}") from None
    if "base" in choices and choices["base"] is None:
        s1 = loaded.get("s1") or packaged_policy("s1")
        loaded["base"] = base_policy(default_policy(), s1.s_f)
    rows: dict[str, PolicyRow] = {}
    for label in choices:
        if label == "demo":
            rows[label] = PolicyRow(label, "r2r-demo", None, 1.0, "")
            continue
        path = save_policy(loaded[label], out / f"{label}.json")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        rows[label] = PolicyRow(label, "dmp-policy", str(path), float(loaded[label].s_f), digest)
    return rows


def table2_metrics(
    trial: Trial, metrics: Mapping[str, Any], s_f: float, refs: CostReferences | None = None
) -> dict[str, Any]:
    """Table 2's columns for one trial, and the eq. 18 terms.

    Returns:

    - ``t_total_s``: the metrics' ``total_time_s`` (first motion to the
      giver's release);
    - ``t_r_s``, ``t_g_s``: when the receiver's hand is told to close and the
      giver's to open, after "go" (:func:`~handoverkit.learning.policy.grip_switch_time`):
      Table 2 lists the policies' times (its demonstration row is Table 1's
      6.834 s and 7.639 s); ``None`` if a hand never acts;
    - ``t_release_s``: the measured release after "go" (the giver's last
      contact; eq. 18's ``t_k,g``) and ``t_load_s``, when the receiver first
      carries part of the weight (the metrics' ``receiver_grasp_time_s``);
    - ``cost_total``, ``cost_wrench`` (``w_F`` times the wrench sum, as in the
      seed's table), ``cost_failure``, ``cost_speed``, ``cost_time``,
      ``cost_torque`` (the other weighted terms) and ``s_f``.

    Args:
        trial: an r2r trial.
        metrics: its :func:`~handoverkit.metrics.compute_metrics`.
        s_f: the row's speed factor.
        refs: the cost's references; default :func:`packaged_references`.
    """
    refs = refs or packaged_references()
    t_go, t_r, t_g = _events(trial)
    cost, parts = rollout_cost(trial, dict(metrics), s_f, refs)

    def after(key: str) -> float | None:
        v = metrics.get(key)
        return None if v is None else float(v) - t_go

    return {
        "t_total_s": metrics.get("total_time_s"),
        "t_r_s": t_r,
        "t_g_s": t_g,
        "t_release_s": after("giver_release_time_s"),
        "t_load_s": after("receiver_grasp_time_s"),
        "cost_total": cost,
        "cost_wrench": parts["wrench"],
        "cost_failure": parts["failure"],
        "cost_speed": parts["speed"],
        "cost_time": parts["time"],
        "cost_torque": parts["torque"],
        "s_f": float(s_f),
    }


_TABLE2_COLUMNS = (
    ("t_total_s", "t_total, s"),
    ("t_r_s", "t_r, s"),
    ("t_g_s", "t_g, s"),
    ("cost_total", "cost_total"),
    ("cost_wrench", "cost_wrench"),
)


def table2(aggregates: Mapping[str, Mapping[str, Any]], *, title: str = "") -> Any:
    """A rich table like seed 001 Table 2 from bench aggregates (means over successful trials).

    Each row also shows its speed factor and its successes; the seed's own
    values (:data:`SEED_TABLE2`) follow in the caption.
    """
    from rich.table import Table

    table = Table(title=title or "seed 001 Table 2, simulated", header_style="bold")
    table.add_column("policy")
    for _, label in _TABLE2_COLUMNS:
        table.add_column(label, justify="right")
    table.add_column("s_f", justify="right")
    table.add_column("success", justify="right")
    for name, agg in aggregates.items():
        stats = agg["metrics"]

        def cell(key: str, stats: Mapping[str, Any] = stats) -> str:
            s = stats.get(key)
            if not s or s["mean"] is None:
                return "-"
            sd = "" if not s["std"] or s["std"] < 5e-4 else f" \u00b1 {s['std']:.3f}"
            return f"{s['mean']:.4g}{sd}"

        table.add_row(
            name,
            *(cell(k) for k, _ in _TABLE2_COLUMNS),
            cell("s_f"),
            f"{agg['successes']}/{agg['trials']}",
        )
    seed = "; ".join(
        f"{name} " + " ".join(f"{SEED_TABLE2[name][k]:g}" for k, _ in _TABLE2_COLUMNS)
        for name in POLICY_ROWS
    )
    table.caption = (
        f"mean (\u00b1 s.d. where >= 0.0005) over successful trials; the seed's robot: {seed}"
    )
    return table


# --------------------------------------------------------------------------- figures


def _events(trial: Trial) -> tuple[float, float | None, float | None]:
    """``t_go`` and the receiver's grasp and the giver's release commands after it (Table 2's)."""
    from handoverkit.errors import InputError
    from handoverkit.learning.policy import grip_switch_time

    t_go = float(trial.meta["t_go_s"])
    times: list[float | None] = []
    for role, closes in (("receiver", True), ("giver", False)):
        try:
            times.append(grip_switch_time(trial, role, t_go, closes))
        except InputError:
            times.append(None)
    return t_go, times[0], times[1]


def _mark_events(ax: Any, t_r: float | None, t_g: float | None, legend: bool) -> None:
    if t_r is not None:
        ax.axvline(t_r, color="0.55", lw=1.2, label="receiver grasps" if legend else None)
    if t_g is not None:
        ax.axvline(t_g, color="#e377c2", lw=1.2, ls=":", label="giver releases" if legend else None)


def _figure(n: int, title: str) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 1.7 * n + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, squeeze=False, sharex=True)[:, 0]
    fig.suptitle(title, fontsize=9)
    return fig, axes


def _save(fig: Any, path: str | os.PathLike[str], dpi: int) -> Path:
    from handoverkit.recording import atomic_write

    if not (isinstance(dpi, int) and 50 <= dpi <= 600):
        raise ConfigError(f"figure dpi: expected an integer in [50, 600], got {dpi!r}")
    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)


_ROLE_COLORS = {"giver": "#1f77b4", "receiver": "#d62728"}


def _per_row_figure(
    trials: Mapping[str, Trial],
    path: str | os.PathLike[str],
    dpi: int,
    title: str,
    ylabel: str,
    series: Any,
) -> Path:
    """One panel per row: ``series(trial, role) -> (t after go, y)`` for both hands, the events."""
    if not trials:
        raise ConfigError(f"{title}: no trials to plot")
    fig, axes = _figure(len(trials), title)
    for i, (ax, (label, trial)) in enumerate(zip(axes, trials.items(), strict=True)):
        _, t_r, t_g = _events(trial)
        for role in _ROLES:
            t, y = series(trial, role)
            ax.plot(t, y, color=_ROLE_COLORS[role], lw=1.0, label=role if i == 0 else None)
        _mark_events(ax, t_r, t_g, legend=i == 0)
        ax.set_ylabel(f"{label}\n{ylabel}", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(lw=0.4, alpha=0.5)
    axes[0].legend(fontsize=7, ncol=4, loc="upper right")
    axes[-1].set_xlabel('time after "go", s', fontsize=8)
    return _save(fig, path, dpi)


def hand_x(trial: Trial, role: str) -> tuple[np.ndarray, np.ndarray]:
    """``role``'s TCP x position after "go" (the arm's own kinematics), m."""
    s = trial.series(f"/{role}/ee/pose")
    t = np.asarray(s.t, dtype=float) - float(trial.meta["t_go_s"])
    keep = t >= 0.0
    return t[keep], np.asarray(s.values, dtype=float)[keep, 0]


def plot_hand_x(trials: Mapping[str, Trial], path: str | os.PathLike[str], dpi: int = 150) -> Path:
    """Like seed 001 Fig. 5: each hand's x position after "go" (:func:`hand_x`), a panel per row.

    The arms' main motion is along the world x axis (the giver on +x, the
    receiver on -x). A grey line marks the receiver's grasp, a pink dotted one
    the giver's release (the commands, Table 2's ``t_r`` and ``t_g``).
    """
    return _per_row_figure(trials, path, dpi, "hand x position (seed 001 Fig. 5)", "x, m", hand_x)


def external_force(trial: Trial, role: str) -> tuple[np.ndarray, np.ndarray]:
    """``role``'s external force magnitude after "go" (:func:`~.cost.external_wrench`), N.

    The sensor's bias is taken from the calibration window before "go", where
    the giver holds the object still (external force: its weight) and the
    receiver's hand is empty (none). Returns the time after "go" and ``|f|``.
    """
    t, w = external_wrench(trial, role)
    meta = trial.meta
    t_go, t_cal = float(meta["t_go_s"]), float(meta.get("t_calibrate_s", 0.0))
    still = (t >= t_cal) & (t < t_go)
    if not np.any(still):
        raise ConfigError(f"external_force: no {role} samples before 'go' to tare")
    expected = np.zeros(3)
    if role == "giver":
        expected[2] = -9.81 * float(meta.get("object_mass_kg") or 0.0)
    f = w[:, :3] - w[still, :3].mean(axis=0) + expected
    keep = t >= t_go
    return t[keep] - t_go, np.linalg.norm(f[keep], axis=1)


def plot_external_force(
    trials: Mapping[str, Trial], path: str | os.PathLike[str], dpi: int = 150
) -> Path:
    """Like seed 001 Fig. 7: the external force at each wrist after "go", a panel per row.

    The force is each wrist's F/T with the robot's model of its hand removed
    (:func:`external_force`), as a robot's external-wrench estimate shows it:
    the object's weight is in it while a hand holds it.
    """
    title = "external force at the wrists (seed 001 Fig. 7)"
    return _per_row_figure(trials, path, dpi, title, "|F_ext|, N", external_force)


def parse_policy_choices(items: Sequence[str]) -> dict[str, str | None]:
    """``["s1=runs/s1/policy.json", "s2"]`` -> ``{"s1": "runs/...", "s2": None}``, in order.

    Raises:
        ConfigError: an empty label or path.
    """
    out: dict[str, str | None] = {}
    for item in items:
        label, sep, path = item.partition("=")
        label = label.strip()
        if not label or (sep and not path.strip()):
            raise ConfigError(f"--policy: expected LABEL or LABEL=PATH, got {item!r}")
        out[label] = path.strip() if sep else None
    return out
