"""Where a bench's time goes, and its speed-up with more workers.

    python benchmarks/bench_bench.py --trials 20 --workers 1 2

Runs ``handoverkit bench`` (the library call) once per ``--workers`` value
into a fresh folder and prints its wall time, the speed-up over the first
value, and a breakdown from ``bench.json``: per-trial wall time (build the
world, run it, score it) against the world loop alone (the ``wall_time_s``
metric), and the extra time of each worker's first trial (imports and loading
the compiled kernels, once per worker process). Timings depend on what else
the machine runs; compare them on the same machine, run back to back.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from handoverkit.bench import BenchConfig, run_bench


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenario", default="r2h")
    ap.add_argument("--controllers", default="threshold")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    first_wall = None
    for workers in args.workers:
        with tempfile.TemporaryDirectory() as tmp:
            config = BenchConfig(
                scenario=args.scenario,
                controllers=tuple(args.controllers.split(",")),
                trials=args.trials,
                workers=workers,
                out_dir=Path(tmp),
            )
            t0 = time.perf_counter()
            result = run_bench(config, progress=False)
            wall = time.perf_counter() - t0
        first_wall = first_wall or wall
        ok = [t for t in result.trials if t["status"] == "ok"]
        elapsed = [t["elapsed_s"] for t in ok]
        loop = [t["metrics"]["wall_time_s"] for t in ok if t["metrics"].get("wall_time_s")]
        typical = statistics.median(elapsed)
        start_up = sorted(elapsed, reverse=True)[:workers]  # each worker's first trial
        print(
            f"workers {workers}: {len(result.trials)} trials in {wall:.1f} s "
            f"(speed-up {first_wall / wall:.2f}x); per trial median {typical:.3f} s, "
            f"world loop median {statistics.median(loop):.3f} s; "
            f"first trial per worker +{statistics.mean(start_up) - typical:.2f} s"
        )


if __name__ == "__main__":
    main()
