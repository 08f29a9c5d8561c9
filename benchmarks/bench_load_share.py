"""Median cost of one :meth:`LoadShareEstimator.update`, in microseconds.

    python benchmarks/bench_load_share.py [--repeat 5] [--rounds 3]

The estimator is calibrated on a synthetic handover stream
(:func:`~handoverkit.estimation.ft_stream.synthetic_handover_stream`) and fed
its remaining 1.5 s sample by sample, as the threshold controller does at
1 kHz: once without an acceleration and once with a fresh ``[a; omega_dot]``
array per tick (the controller builds one from its differenced twist). Each
update is timed alone (``perf_counter_ns``, whose own cost, some 0.1 us, is
included); a round's figure is the median over every sample of
``--repeat`` streams, and the table shows the lowest of ``--rounds`` rounds
(the one least disturbed by other processes). Both paths are measured: the
numpy reference (``compiled=False``) and the numba kernel (``compiled=True``,
compiled or loaded before timing). OPENBLAS_NUM_THREADS=1 as in the control
process.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from handoverkit import jit
from handoverkit.estimation.ft_stream import SyntheticStreamParams, synthetic_handover_stream
from handoverkit.estimation.load_share import LoadShareEstimator

CAL_S = 0.5  # calibration window at the start of the synthetic stream


def _times_us(seed: int, compiled: bool, with_accel: bool) -> list[float]:
    """Per-update wall times of one stream after its calibration, us."""
    sp = SyntheticStreamParams(seed=seed)
    s = synthetic_handover_stream(sp)
    n_cal = int(np.count_nonzero(s.t_s < CAL_S))
    est = LoadShareEstimator(sp.load_share_params(), compiled=compiled)
    est.calibrate(s.wrench_ft[:n_cal], s.q_world_ft[0], t_end_s=float(s.t_s[n_cal - 1]))
    rng = np.random.default_rng(seed)
    acc = np.hstack([rng.normal(0.0, 0.5, (len(s), 3)), rng.normal(0.0, 2.0, (len(s), 3))])
    ts = s.t_s.tolist()
    ws = list(s.wrench_ft)
    qs = list(s.q_world_ft)
    accs = [row.tolist() for row in acc]
    clock = time.perf_counter_ns
    out = []
    for k in range(n_cal, len(s)):
        a = np.array(accs[k]) if with_accel else None  # made outside the timed call
        t0 = clock()
        est.update(ts[k], ws[k], qs[k], a)
        out.append((clock() - t0) * 1e-3)
    return out


def _round_us(repeat: int, compiled: bool, with_accel: bool) -> float:
    """Median per-update time over the streams of seeds ``0..repeat-1``, us."""
    return statistics.median(
        [x for seed in range(repeat) for x in _times_us(seed, compiled, with_accel)]
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="streams per round (seeds 0..)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds; the lowest median is shown")
    args = ap.parse_args()
    paths = [("numpy", False)] + ([("compiled", True)] if jit.ENABLED else [])
    if jit.ENABLED:
        jit.warm_up()
    print(f"{'us per update (median)':30s} " + " ".join(f"{p:>9s}" for p, _ in paths))
    for label, with_accel in (("no acceleration", False), ("with acceleration", True)):
        row = []
        for _, compiled in paths:
            _times_us(100, compiled, with_accel)  # warm caches and branches
            row.append(
                min(_round_us(args.repeat, compiled, with_accel) for _ in range(args.rounds))
            )
        print(f"{label:30s} " + " ".join(f"{v:9.2f}" for v in row))
    if not jit.ENABLED:
        print(f"(no compiled column: {jit.REASON})")


if __name__ == "__main__":
    main()
