"""Median cost of one GMR query ``E[y | x]``, in microseconds, for K = 4..8 and D = 2..7.

    python benchmarks/bench_gmr.py

The fluid controller's coupled dynamical systems (seed 000 eq. 8-10) query a
Gaussian mixture regression every 1 kHz tick. Each row is one random,
well-conditioned mixture of ``K`` components over ``D`` dims, split into
``d_in = D // 2`` inputs and ``D - d_in`` outputs, queried at a point near its
data. Columns:

- ``predict``: :meth:`GMRConditional.predict`, the precomputed fast path.
- ``direct``: :func:`gmr_direct`, the reference from the definition (scipy
  densities and a solve per component per call).
- ``sklearn``: the responsibilities from scikit-learn's
  ``GaussianMixture.predict_proba`` on the input marginal (input validation
  included, as a library call does it), then the precomputed component lines;
  blank without scikit-learn.
- ``batch/row``: :meth:`GMRConditional.predict_batch` on 1000 queries, per query.

Each figure is the median of ``--repeat`` ``timeit`` batches of ``--number``
calls (the direct and sklearn columns use a tenth as many); set
OPENBLAS_NUM_THREADS=1 (done here) as the control process does.
"""

from __future__ import annotations

import argparse
import os
import statistics
import timeit
from collections.abc import Callable

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from handoverkit.motion.gmr import GaussianMixtureModel, GMRConditional, gmr_direct


def _median_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    fn()
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _model(rng: np.random.Generator, k: int, d: int) -> GaussianMixtureModel:
    b = rng.normal(size=(k, d, d))
    covariances = b @ np.swapaxes(b, 1, 2) / d + 0.2 * np.eye(d)
    weights = rng.uniform(0.2, 1.0, size=k)
    return GaussianMixtureModel(weights / weights.sum(), 3.0 * rng.normal(size=(k, d)), covariances)


def _sklearn_query(
    model: GaussianMixtureModel, cond: GMRConditional
) -> Callable[[np.ndarray], np.ndarray] | None:
    """``x -> E[y | x]`` with scikit-learn's responsibilities, or None without scikit-learn."""
    try:
        from sklearn.mixture import GaussianMixture
    except ImportError:
        return None
    ii = np.array(cond.input_dims)
    s_xx = model.covariances[:, ii][:, :, ii]
    gm = GaussianMixture(n_components=model.n_components, covariance_type="full")
    gm.weights_ = model.weights
    gm.means_ = model.means[:, ii]
    gm.covariances_ = s_xx
    gm.precisions_cholesky_ = np.linalg.inv(np.linalg.cholesky(s_xx)).transpose(0, 2, 1)
    gm.n_features_in_ = cond.d_in
    a, b = cond.regression, cond.offsets

    def query(x: np.ndarray) -> np.ndarray:
        h = gm.predict_proba(x[None, :])[0]
        return h @ (np.einsum("koi,i->ko", a, x) + b)

    return query


def _row(rng: np.random.Generator, k: int, d: int, number: int, repeat: int) -> str:
    """One table row: a random ``K``-component model over ``D`` dims, every column timed."""
    d_in = max(1, d // 2)
    i_dims, o_dims = list(range(d_in)), list(range(d_in, d))
    model = _model(rng, k, d)
    cond = model.conditional(i_dims, o_dims)
    x = model.means[0, :d_in] + 0.5 * rng.normal(size=d_in)
    batch = model.means[rng.integers(k, size=1000), :d_in] + rng.normal(size=(1000, d_in))
    slow = max(1, number // 10)
    fast = _median_us(lambda: cond.predict(x), number, repeat)
    ref = _median_us(lambda: gmr_direct(model, x, i_dims, o_dims), slow, repeat)
    query = _sklearn_query(model, cond)
    lib = f"{'':9s}"
    if query is not None:
        np.testing.assert_allclose(query(x), cond.predict(x), rtol=1e-9, atol=1e-9)
        lib = f"{_median_us(lambda: query(x), slow, repeat):9.1f}"
    per_row = _median_us(lambda: cond.predict_batch(batch), slow, repeat) / len(batch)
    return f"{k:2d} {d:2d} {d_in:3d} {d - d_in:3d} {fast:9.1f} {ref:9.1f} {lib} {per_row:9.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--components", type=int, nargs="+", default=[4, 5, 6, 7, 8])
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 3, 4, 5, 6, 7])
    ap.add_argument("--number", type=int, default=2000, help="calls per timeit batch")
    ap.add_argument("--repeat", type=int, default=7, help="timeit batches per figure")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    print(f"{'K':>2s} {'D':>2s} {'in':>3s} {'out':>3s} {'predict':>9s} {'direct':>9s}", end="")
    print(f" {'sklearn':>9s} {'batch/row':>9s}   (us, median)")
    for k in args.components:
        for d in args.dims:
            print(_row(rng, k, d, args.number, args.repeat), flush=True)


if __name__ == "__main__":
    main()
