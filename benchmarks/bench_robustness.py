"""Robot controllers against partners and objects outside the nominal ranges (issue 8, section 4).

    python benchmarks/bench_robustness.py --trials 5 --out runs/bench_robustness.jsonl

For each scenario (``r2h``: the robot gives; ``h2r``: it receives), each
controller (default ``fluid`` and ``threshold``) and each case, runs trials
0..N-1 with the seeds ``handoverkit bench`` uses (``--seed S``: trial ``i``
has ``trial_seed(S, i)``), so the nominal case's trial ``i`` is ``handoverkit
bench``'s trial ``i``. The cases:

=========  ===============================================================
case       the partner or the object
=========  ===============================================================
nominal    the ``nominal`` person and the bottle
late       the ``late`` person (reacts late, slow ramp and unloading)
hasty      the ``hasty`` person (grabs and yanks)
firm       the ``firm`` person (grips three to five times harder)
heavy      the nominal person; the bottle weighs twice what everyone is told
slippery   the nominal person; the bottle has half the friction everyone assumes
=========  ===============================================================

What matters: as giver (``r2h``) a controller must never drop the object; as
receiver (``h2r``) it must never end in a tug of war (``stalemate``). The
table counts successes, drops, stalemates and timeouts, with the median
internal force maximum over the successful trials. One JSON line per finished
trial: an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import os
import statistics
from collections import Counter
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from handoverkit.workers import read_jsonl, run_jsonl, trial_seed

CASES: dict[str, dict[str, Any]] = {
    "nominal": {},
    "late": {"human_profile": "late"},
    "hasty": {"human_profile": "hasty"},
    "firm": {"human_profile": "firm"},
    "heavy": {"object_mass_scale": 2.0},
    "slippery": {"object_friction_scale": 0.5},
}
"""Case name -> scenario overrides."""

KEYS = ("success", "failure", "passing_time_s", "internal_force_max_N")


def _trial(job: tuple[str, str, str, int, int]) -> dict[str, Any]:
    from handoverkit.errors import HandoverError
    from handoverkit.runner import RunOptions, run

    scenario, controller, case, index, seed = job
    row: dict[str, Any] = {
        "scenario": scenario, "controller": controller, "case": case, "index": index, "seed": seed
    }  # fmt: skip
    overrides = {"seed": seed, "controller": controller, **CASES[case]}
    try:
        res = run(RunOptions(scenario=scenario, overrides=overrides, progress=False))
        row.update({k: res.metrics[k] for k in KEYS})
    except HandoverError as exc:
        row.update(success=False, failure=f"error: {exc}")
    return row


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--trials", type=int, default=5, help="trials per case (default 5)")
    ap.add_argument("--seed", type=int, default=0, help="bench seed (default 0)")
    ap.add_argument("--controllers", default="fluid,threshold")
    ap.add_argument("--scenarios", nargs="+", default=["r2h", "h2r"])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=Path("runs/bench_robustness.jsonl"))
    args = ap.parse_args()
    controllers = [c for c in args.controllers.split(",") if c]
    rows = read_jsonl(args.out)
    done = {(r["scenario"], r["controller"], r["case"], r["seed"]) for r in rows}
    jobs = [
        (sc, ctrl, case, i, trial_seed(args.seed, i))
        for sc in args.scenarios
        for case in args.cases
        for ctrl in controllers
        for i in range(args.trials)
        if (sc, ctrl, case, trial_seed(args.seed, i)) not in done
    ]
    rows += run_jsonl(args.out, _trial, jobs, workers=args.workers)
    wanted = {trial_seed(args.seed, i) for i in range(args.trials)}
    print(
        f"{'scenario':8s} {'case':9s} {'controller':10s} {'success':>8s} "
        f"{'drop':>5s} {'stalemate':>9s} {'timeout':>7s} {'f_int max':>9s}"
    )
    for sc in args.scenarios:
        for case in args.cases:
            for ctrl in controllers:
                sel = [
                    r
                    for r in rows
                    if (r["scenario"], r["case"], r["controller"]) == (sc, case, ctrl)
                    and r["seed"] in wanted
                ]
                if not sel:
                    continue
                fails = Counter(r["failure"] for r in sel if not r["success"])
                f_max = [
                    r["internal_force_max_N"]
                    for r in sel
                    if r["success"] and r.get("internal_force_max_N") is not None
                ]
                med = f"{statistics.median(f_max):.2f} N" if f_max else "-"
                n_ok = sum(bool(r["success"]) for r in sel)
                print(
                    f"{sc:8s} {case:9s} {ctrl:10s} {n_ok:>4d}/{len(sel):<3d} "
                    f"{fails['drop']:>5d} {fails['stalemate']:>9d} {fails['timeout']:>7d} "
                    f"{med:>9s}"
                )


if __name__ == "__main__":
    main()
