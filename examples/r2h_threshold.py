"""Run one robot-to-human handover with the threshold baseline and print its metrics.

    python examples/r2h_threshold.py [seed]

The same objects the ``handoverkit`` command uses, from Python: a config,
one call, a metrics dict (and a Trial with every signal of every tick).
"""

from __future__ import annotations

import sys

from handoverkit.runner import RunOptions, run


def main(seed: int = 0) -> dict:
    result = run(RunOptions(scenario="r2h", overrides={"seed": seed}, progress=False))
    m = result.metrics
    print(
        f"seed {seed}: success={m['success']} passing={m['passing_time_s']:.3f} s "
        f"mean |f_int|={m['internal_force_mean_N']:.2f} N "
        f"giver release at {m['giver_release_time_s']:.2f} s"
    )
    alpha_hat = result.trial.values("/giver/signal/alpha_hat")[:, 0]
    print(f"robot's own load-share estimate at the end: {alpha_hat[-1]:.2f}")
    return m


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
