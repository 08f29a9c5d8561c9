"""Median cost of one role's per-tick evaluation of the fluid model, in microseconds.

    python benchmarks/bench_cds.py [--model MODEL.json] [--number 1000] [--rounds 15]

The fluid controller evaluates, every 1 kHz tick and for its role, the
coupled dynamical systems of seed 000 eq. 8-10 (:mod:`handoverkit.motion.cds`):
the arm's desired velocity, the angular velocity and the grip-force rate.
Without ``--model`` the script fits a model to synthetic demonstrations
(:func:`handoverkit.learning.fluid.synthetic_demos`, 12 demonstrations,
needs scikit-learn, some 10-20 s) first. Two columns: ``numpy``, the
reference path (``compiled=False``), and ``compiled``: the whole tick as one
numba kernel (``_role_tick_kernel``), the GMR sums alone through the kernel of
:class:`~handoverkit.motion.cds.GMRStack`. Rows:

- ``GiverDS.step`` / ``ReceiverDS.step``: one role's whole tick (three GMR
  queries through one :class:`~handoverkit.motion.cds.GMRStack`, three
  table lookups, the stability correction, the feed-forward, the checks).
- ``  GMRStack sums (3 conditionals)``: the packed query alone.
- ``  table lookup``: one tabulated ``g(s)`` with its slope.
- ``  z_of``: the auxiliary variable.
- ``GMRConditional.predict (arm f, reference)``: one precomputed query of
  :mod:`handoverkit.motion.gmr`, the path the stack replaces three times over.
- ``gmr_direct x3 (definition)``: the three queries from the definition.

Each figure is the median over ``--rounds`` rounds of one ``timeit`` batch of
``--number`` calls at a mid-handover state; the rows take turns within each
round, so a change in the machine's load hits every row alike. Set
OPENBLAS_NUM_THREADS=1 (done here) as the control process does. On a shared
machine the figures move with its load: compare rows of one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import timeit
from collections.abc import Callable

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from handoverkit import jit
from handoverkit.motion.cds import FluidModel, load_fluid_model, z_of
from handoverkit.motion.gmr import gmr_direct


def _medians_us(rows: dict[str, tuple[Callable[[], object], int]], rounds: int) -> dict[str, float]:
    """Median per call over ``rounds`` rounds in which every row runs one batch in turn."""
    times: dict[str, list[float]] = {name: [] for name in rows}
    for fn, _ in rows.values():
        fn()
    for _ in range(rounds):
        for name, (fn, number) in rows.items():
            times[name].append(timeit.timeit(fn, number=number) / number * 1e6)
    return {name: statistics.median(t) for name, t in times.items()}


def _model(path: str | None) -> FluidModel:
    if path:
        return load_fluid_model(path)
    from handoverkit.learning.fluid import fit_fluid_model, synthetic_demos

    demos = synthetic_demos(12, seed=0, rate_hz=200.0, spread=0.3)
    return fit_fluid_model(demos, seed=0, max_components=5)


def _rows(
    model: FluidModel,
    compiled: bool,
    p: np.ndarray,
    q: np.ndarray,
    alpha: float,
    alpha_dot: float,
    z: float,
    e: np.ndarray,
    n: int,
) -> dict[str, tuple[Callable[[], object], int]]:
    """One column's rows: ``(call, calls per batch)`` by name."""
    giver = model.giver_ds(compiled=compiled)
    receiver = model.receiver_ds(compiled=compiled)
    x_f = p - giver.arm.attractor(alpha)
    sums_in = (*x_f.tolist(), *e.tolist(), 0.3, 1.0)
    return {
        "GiverDS.step": (lambda: giver.step(p, q, alpha, 6.0, alpha_dot_g=alpha_dot), n),
        "ReceiverDS.step": (lambda: receiver.step(p, q, z, 3.0, z_dot=-0.4), n),
        "  GMRStack sums (3 conditionals)": (lambda: giver.stack._sums(sums_in), n),
        "  table lookup": (lambda: giver.arm.attractor_table(alpha), n),
        "  z_of": (lambda: z_of(p, alpha), n),
        "GMRConditional.predict (arm f, reference)": (lambda: giver.arm.f.predict(x_f), n),
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--model", help="a fluid-model JSON file (default: fit one to synthetic demos)")
    ap.add_argument("--number", type=int, default=1000, help="calls per timeit batch")
    ap.add_argument("--rounds", type=int, default=15, help="rounds of batches")
    args = ap.parse_args()
    model = _model(args.model)
    p = np.array([-0.02, 0.004, -0.006])  # 2 cm before the handover position
    q = np.array([0.998, 0.04, -0.03, 0.02])
    q /= np.linalg.norm(q)
    alpha, alpha_dot = 0.8, -2.0  # mid passing phase
    z = z_of(p, alpha)
    e = np.array([0.01, -0.02, 0.01])
    n = args.number
    columns: dict[str, dict[str, tuple[Callable[[], object], int]]] = {}
    for label, compiled in (("numpy", False), ("compiled", True)):
        if compiled and not jit.ENABLED:
            continue
        columns[label] = _rows(model, compiled, p, q, alpha, alpha_dot, z, e, n)
    x_f = p - model.giver_ds(compiled=False).arm.attractor(alpha)
    columns["numpy"]["gmr_direct x3 (definition)"] = (
        lambda: (
            gmr_direct(model.giver.arm, x_f, [0, 1, 2], [3, 4, 5]),
            gmr_direct(model.giver.angular, e, [0, 1, 2], [3, 4, 5]),
            gmr_direct(model.giver.grip, np.array([0.3]), [0], [1]),
        ),
        max(1, n // 50),
    )
    rows = {f"{label}|{name}": row for label, col in columns.items() for name, row in col.items()}
    out = _medians_us(rows, args.rounds)
    print(f"components per GMM: {dict(model.info.get('components', {}))}")
    print(f"{'us per call (median)':44s} {'numpy':>9s} {'compiled':>9s}")
    for name in columns["numpy"]:
        fast = out.get(f"compiled|{name}")
        cell = f"{fast:9.1f}" if fast is not None else f"{'':>9s}"
        print(f"{name:44s} {out[f'numpy|{name}']:9.1f} {cell}")


if __name__ == "__main__":
    main()
