"""Success over the object registry: every object, every pairing, several seeds.

    python benchmarks/bench_registry.py --seeds 6 --out runs/bench_registry.jsonl

Runs every pairing (``r2h``, ``h2r``, ``r2r``, ``h2h``; ``--scenarios`` to
choose) with a controller (default ``threshold``; unused by ``h2h``) for
every registered object and seeds ``0..N-1`` on a local process pool, and prints a
success table with the median passing time and internal force per object.
One JSON line per finished trial: an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from handoverkit.objects import OBJECTS
from handoverkit.scenario import SCENARIOS
from handoverkit.workers import read_jsonl, run_jsonl

KEYS = ("success", "failure", "passing_time_s", "internal_force_mean_N", "real_time_factor")


def _trial(job: tuple[str, str, int, str]) -> dict:
    from handoverkit.errors import HandoverError
    from handoverkit.runner import RunOptions, run

    scenario, obj, seed, controller = job
    row: dict = {"scenario": scenario, "object": obj, "seed": seed, "controller": controller}
    try:
        res = run(
            RunOptions(
                scenario=scenario,
                overrides={"seed": seed, "object": obj, "controller": controller},
                progress=False,
            )
        )
        row.update({k: res.metrics[k] for k in KEYS})
    except HandoverError as exc:
        row.update(success=False, failure=f"error: {exc}")
    return row


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.3f}" if values else "-"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--controller", default="threshold")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--objects", nargs="+", default=sorted(OBJECTS))
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", type=Path, default=Path("runs/bench_registry.jsonl"))
    args = ap.parse_args()
    rows = read_jsonl(args.out)
    done = {(r["scenario"], r["object"], r["seed"], r["controller"]) for r in rows}
    jobs = [
        (sc, obj, seed, args.controller)
        for sc in args.scenarios
        for obj in args.objects
        for seed in range(args.seeds)
        if (sc, obj, seed, args.controller) not in done
    ]
    rows += run_jsonl(args.out, _trial, jobs, workers=args.workers)
    print(f"{'scenario':8s} {'object':13s} {'success':>8s} {'passing_s':>10s} {'f_int_N':>8s}")
    for sc in args.scenarios:
        for obj in args.objects:
            sel = [
                r
                for r in rows
                if r["scenario"] == sc and r["object"] == obj and r["controller"] == args.controller
            ]
            if not sel:
                continue
            ok = [r for r in sel if r["success"]]
            pt = [r["passing_time_s"] for r in ok if r.get("passing_time_s") is not None]
            fi = [
                r["internal_force_mean_N"] for r in ok if r.get("internal_force_mean_N") is not None
            ]
            print(
                f"{sc:8s} {obj:13s} {len(ok):>4d}/{len(sel):<3d} "
                f"{_median(pt):>10s} {_median(fi):>8s}"
            )


if __name__ == "__main__":
    main()
