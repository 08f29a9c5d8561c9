"""The load-share estimator on a synthetic wrist F/T stream (no physics).

    python examples/synthetic_ft.py [seed] [out.png]

A giver's hand holds a 0.5 kg object still while its load share falls from 1
to 0 along a 0.4 s minimum-jerk ramp (seed 000 II-A) and the receiver
squeezes; the stream is what the wrist sensor reads, with bias and 0.05 N
noise (:mod:`handoverkit.estimation.ft_stream`). The estimator is tared on
the first 0.5 s (seed 000 VI-2) and then run sample by sample, as a 1 kHz
controller would; its estimate is compared with the truth, including the
passing-phase duration (eps_alpha = 0.05, seed 000 VI-4) from both.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from handoverkit.estimation.ft_stream import SyntheticStreamParams, synthetic_handover_stream
from handoverkit.estimation.load_share import LoadShareEstimator
from handoverkit.metrics import EPS_ALPHA

CALIBRATION_S = 0.5


def _in_band_s(t: np.ndarray, alpha: np.ndarray) -> float:
    """Total time with eps < alpha < 1 - eps (sample by sample), s."""
    band = (alpha > EPS_ALPHA) & (alpha < 1.0 - EPS_ALPHA)
    return float(np.count_nonzero(band) * np.median(np.diff(t)))


def main(seed: int = 0, out: str | None = None) -> dict:
    sp = SyntheticStreamParams(seed=seed)
    stream = synthetic_handover_stream(sp)
    est = LoadShareEstimator(sp.load_share_params())
    n_cal = int(np.count_nonzero(stream.t_s < CALIBRATION_S))
    est.calibrate(stream.wrench_ft[:n_cal], stream.q_world_ft[0], t_end_s=stream.t_s[n_cal - 1])
    n = len(stream)
    alpha_hat = np.full(n - n_cal, np.nan)
    f_int_hat = np.full(n - n_cal, np.nan)
    step_us = np.zeros(n - n_cal)
    for i, k in enumerate(range(n_cal, n)):
        t0 = time.perf_counter_ns()
        e = est.update(stream.t_s[k], stream.wrench_ft[k], stream.q_world_ft[k])
        step_us[i] = (time.perf_counter_ns() - t0) * 1e-3
        alpha_hat[i] = e.alpha
        f_int_hat[i] = float(np.linalg.norm(e.u_int[:3]))
    t = stream.t_s[n_cal:]
    alpha_true = stream.alpha_true[n_cal:]
    err = alpha_hat - alpha_true
    m = {
        "seed": seed,
        "alpha_error_rms": float(np.sqrt(np.mean(err**2))),
        "alpha_error_max": float(np.max(np.abs(err))),
        "passing_time_s": _in_band_s(t, alpha_true),
        "passing_time_sensed_s": _in_band_s(t, alpha_hat),
        "internal_force_max_N": float(np.max(np.abs(stream.u_int_true[:, 0]))),
        "internal_force_max_sensed_N": float(np.max(f_int_hat)),
        "rejected_samples": est.n_rejected,
        "estimator_update_us_median": float(np.median(step_us)),
    }
    # The estimate is good when it tracks the ramp and times the passing phase.
    m["success"] = bool(
        m["alpha_error_rms"] < 0.03
        and abs(m["passing_time_sensed_s"] - m["passing_time_s"]) < 0.015
    )
    print(
        f"seed {seed}: success={m['success']} alpha rms error {m['alpha_error_rms']:.4f}, "
        f"passing {m['passing_time_s']:.3f} s (true) / {m['passing_time_sensed_s']:.3f} s "
        f"(estimated), update {m['estimator_update_us_median']:.1f} us median"
    )
    if out is not None:
        from handoverkit.plots import plot_load_share_estimate

        path = plot_load_share_estimate(
            t,
            alpha_true,
            alpha_hat,
            np.linalg.norm(stream.u_int_true[n_cal:, :3], axis=1),
            f_int_hat,
            Path(out),
            title=f"synthetic F/T stream (no physics), seed {seed}",
        )
        print(f"wrote {path}")
    return m


if __name__ == "__main__":
    main(
        int(sys.argv[1]) if len(sys.argv) > 1 else 0,
        sys.argv[2] if len(sys.argv) > 2 else None,
    )
