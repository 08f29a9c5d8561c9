"""Real-time factor and controller step time of whole simulated trials.

    python benchmarks/bench_realtime.py --seeds 5 --out runs/bench_realtime.jsonl

Runs ``r2h``, ``h2r`` and ``r2r`` (the controller in both arms) with the
threshold controller for each seed and prints the median real-time factor
(simulated seconds per wall second of the world loop) and the controller's
median and p99 ``step`` time. Results are
appended one JSON line per trial, so an interrupted benchmark resumes where it
stopped (trials already in the file are skipped). Timings depend on the
machine: report them with the machine they came from.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from handoverkit.progress import SimProgress
from handoverkit.runner import RunOptions, run


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--scenarios", nargs="+", default=["r2h", "h2r", "r2r"])
    ap.add_argument("--controller", default="threshold")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_realtime.jsonl"))
    args = ap.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done = set()
    rows = []
    if args.out.exists():
        for line in args.out.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                done.add((row["scenario"], row["seed"]))
                rows.append(row)
    todo = [(s, k) for s in args.scenarios for k in range(args.seeds) if (s, k) not in done]
    bar = SimProgress(len(todo), description="trials", unit="trials") if todo else None
    for scenario, seed in todo:
        res = run(
            RunOptions(
                scenario=scenario,
                overrides={"seed": seed, "controller": args.controller},
                progress=False,
            )
        )
        row = {
            k: res.metrics[k]
            for k in (
                "scenario",
                "seed",
                "success",
                "real_time_factor",
                "controller_step_us_median",
                "controller_step_us_p99",
                "sim_time_s",
                "wall_time_s",
            )
        }
        with args.out.open("a") as fh:  # one complete line per finished trial
            fh.write(json.dumps(row) + "\n")
        rows.append(row)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    for scenario in args.scenarios:
        sel = [r for r in rows if r["scenario"] == scenario]
        if not sel:
            continue
        rtf = statistics.median(r["real_time_factor"] for r in sel)
        med = statistics.median(r["controller_step_us_median"] for r in sel)
        p99 = statistics.median(r["controller_step_us_p99"] for r in sel)
        ok = sum(bool(r["success"]) for r in sel)
        print(
            f"{scenario}: {len(sel)} trials, {ok} successful, real-time factor median {rtf:.2f}, "
            f"controller step median {med:.1f} us, p99 {p99:.1f} us"
        )


if __name__ == "__main__":
    main()
