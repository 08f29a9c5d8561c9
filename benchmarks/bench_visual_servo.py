"""Seed 004 Fig. 6: visual servoing onto an object the person keeps moving, EKF on and off.

    MUJOCO_GL=egl python benchmarks/bench_visual_servo.py --trials 10 --out runs/bench_vs

Each trial is ``handoverkit run h2r --controller haptic-fsm --vision
--human-profile mover --object box-large`` with the seeds ``handoverkit bench``
uses (``--seed S``: trial ``i`` has ``trial_seed(S, i)``), once with the EKF
and once without (``--no-ekf``), in one of two modes:

``track`` (default; the figure's experiment)
    ``eps_vs = 0``: the servo never declares the grasp location reached, so
    the robot keeps its camera on the moving object until the trial times out
    (``--timeout``, default 12 s) and never grasps; it servoes to 8 cm short of
    the grasp (``standoff_m``), so its fingers never touch the object and the
    person, feeling nothing, keeps moving it.
``h2r``
    the whole H2R of seed 004: servo, grasp, move back, hold. Reports success.

Per trial, from the recording: the RMS of the feature error norm ``|e|``
(``/receiver/signal/vs_error_m``, per tick, so time-weighted) from
``--settle`` seconds after the servo started (the initial decrease excluded)
to its end; the share of the commanded translational speed that comes from
the disturbance estimate, ``mean |v_d| / (mean |v_d| + mean |v_cl|)``; the
fraction of frames without a measurement; the trial's real-time factor
(simulated over wall-clock seconds, renderer included). One JSON line per
finished trial in ``OUT/rows.jsonl``: an interrupted run resumes where it
stopped. ``OUT/fig6_ekf.png`` and ``OUT/fig6_no_ekf.png`` are
:func:`~handoverkit.plots.plot_visual_servo` of trial 0.

Trials run one at a time by default (each has its own renderer process).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

from handoverkit.workers import read_jsonl, run_jsonl, trial_seed

ROLE = "receiver"
TRACK_STANDOFF_M = 0.08  # track mode: the fingers stay this far short of the grasp


def servo_stats(trial: Any, settle_s: float) -> dict[str, Any]:
    """RMS feature error after ``settle_s`` of servoing, the disturbance share, lost frames."""
    import numpy as np

    def series(name: str) -> tuple[np.ndarray, np.ndarray]:
        topic = f"/{ROLE}/signal/{name}"
        if topic not in trial:
            return np.zeros(0), np.zeros(0)
        s = trial.series(topic)
        return s.t, np.asarray(s.values, dtype=float)[:, 0]

    t, e = series("vs_error_m")
    finite = np.isfinite(e)
    if not np.any(finite):
        return {"servo_s": 0.0, "rms_error_mm": None, "disturbance_share": None, "lost": None}
    t0 = float(t[finite][0])
    late = finite & (t >= t0 + settle_s)
    rms = float(np.sqrt(np.mean(e[late] ** 2))) if np.any(late) else math.nan
    _, v_cl = series("vs_v_cl_mps")
    _, v_d = series("vs_v_d_mps")
    share = math.nan
    if len(v_cl) == len(e) and len(v_d) == len(e) and np.any(late):
        a, b = float(np.nanmean(v_d[late])), float(np.nanmean(v_cl[late]))
        share = a / (a + b) if a + b > 0 else math.nan
    _, tracked = series("vs_tracked")
    lost = float(np.mean(tracked[np.isfinite(tracked)] < 0.5)) if len(tracked) else math.nan
    return {
        "servo_s": float(t[finite][-1] - t0),
        "rms_error_mm": None if math.isnan(rms) else 1e3 * rms,
        "disturbance_share": None if math.isnan(share) else share,
        "lost": None if math.isnan(lost) else lost,
    }


def _trial(job: tuple[str, bool, int, int, float, float, str, str]) -> dict[str, Any]:
    from handoverkit.errors import HandoverError
    from handoverkit.runner import RunOptions, run

    mode, ekf, index, seed, timeout_s, settle_s, obj, out = job
    row: dict[str, Any] = {"mode": mode, "ekf": ekf, "index": index, "seed": seed}
    vision: dict[str, Any] = {"use_ekf": ekf}
    if mode == "track":
        vision["servo"] = {"eps_vs": 0.0}
        vision["standoff_m"] = TRACK_STANDOFF_M
    overrides = {
        "seed": seed,
        "controller": "haptic-fsm",
        "object": obj,
        "human_profile": "mover",
        "vision": True,
        "timeout_s": timeout_s,
        "controller_params": {"vision": vision},
    }
    try:
        res = run(RunOptions(scenario="h2r", overrides=overrides, progress=False))
    except HandoverError as exc:
        row.update(success=False, failure=f"error: {exc}")
        return row
    trial = res.trial
    assert trial is not None
    row.update(success=res.metrics.get("success"), failure=res.metrics.get("failure"))
    row.update(servo_stats(trial, settle_s))
    row["sim_s"] = sim = float(trial.meta["sim_time_s"])
    row["wall_s"] = wall = float(trial.meta["wall_time_s"])
    row["real_time_factor"] = sim / wall if wall > 0 else None
    if index == 0:
        from handoverkit.plots import plot_visual_servo

        eps = None if mode == "track" else 0.0075
        name = "fig6_ekf.png" if ekf else "fig6_no_ekf.png"
        plot_visual_servo(trial, Path(out) / f"{mode}_{name}", ROLE, eps_vs_m=eps)
    return row


def _fmt(values: list[float], unit: str = "", scale: float = 1.0) -> str:
    v = [x * scale for x in values if x is not None and math.isfinite(x)]
    if not v:
        return "-"
    if len(v) == 1:
        return f"{v[0]:.2f}{unit}"
    return f"{statistics.mean(v):.2f} +- {statistics.stdev(v):.2f}{unit}"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--trials", type=int, default=10, help="trials per setting (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="bench seed (default 0)")
    ap.add_argument("--mode", choices=["track", "h2r"], default="track")
    ap.add_argument("--object", default="box-large")
    ap.add_argument("--timeout", type=float, default=12.0, help="trial timeout, s (default 12)")
    ap.add_argument("--settle", type=float, default=2.0, help="servo time excluded, s (default 2)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/bench_vs"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "rows.jsonl"
    rows = read_jsonl(path)
    done = {(r["mode"], r["ekf"], r["seed"]) for r in rows}
    jobs = [
        (args.mode, ekf, i, trial_seed(args.seed, i), args.timeout, args.settle, args.object,
         str(args.out))
        for ekf in (True, False)
        for i in range(args.trials)
        if (args.mode, ekf, trial_seed(args.seed, i)) not in done
    ]  # fmt: skip
    rows += run_jsonl(path, _trial, jobs, workers=args.workers)
    wanted = {trial_seed(args.seed, i) for i in range(args.trials)}
    print(
        f"mode {args.mode}, object {args.object}, {args.trials} mover trials, "
        f"error RMS from {args.settle:g} s after the servo starts"
    )
    print(
        f"{'EKF':5s} {'n':>3s} {'success':>8s} {'RMS |e| [mm]':>16s} {'|v_d| share':>14s} "
        f"{'frames lost':>12s} {'real-time factor':>17s}"
    )
    for ekf in (True, False):
        sel = [
            r for r in rows if r["mode"] == args.mode and r["ekf"] == ekf and r["seed"] in wanted
        ]
        if not sel:
            continue
        n_ok = sum(bool(r.get("success")) for r in sel)
        print(
            f"{'on' if ekf else 'off':5s} {len(sel):>3d} {n_ok:>4d}/{len(sel):<3d} "
            f"{_fmt([r.get('rms_error_mm') for r in sel]):>16s} "
            f"{_fmt([r.get('disturbance_share') for r in sel]):>14s} "
            f"{_fmt([r.get('lost') for r in sel]):>12s} "
            f"{_fmt([r.get('real_time_factor') for r in sel]):>17s}"
        )


if __name__ == "__main__":
    main()
