"""Gaussian mixture models and a fast Gaussian mixture regression (seed 000 sec. V-A, eq. 8-10).

Seed 000 learns each coupled dynamical system of the fluid handover
controller (eq. 8-10, after Shukla and Billard's CDS) as a Gaussian mixture
over the joint of a DS's input and output, e.g. ``P(alpha_g, p_g)`` and
``P(p_g_dot, p_g)``, and drives the arm and the grip by the conditional mean,
``g_g(alpha_g) = E[p_g | alpha_g]``. That conditional runs every control
tick (1 kHz), so it is precomputed once per (model, input dims, output dims).

The maths. A mixture of ``K`` Gaussians over ``D`` dims has weights ``pi_k``,
means ``mu_k`` and covariances ``S_k``. Split the dims into the inputs
``x`` (dims ``I``) and the outputs ``y`` (dims ``O``; any other dims are
marginalised out, which for a Gaussian is taking the sub-blocks)::

    mu_k = [mu_x; mu_y],   S_k = [[S_xx, S_xy], [S_yx, S_yy]]

Each component's conditional is Gaussian, ``y | x, k ~ N(m_k(x), C_k)``::

    A_k    = S_yx S_xx^-1                   regression matrix, (d_out, d_in)
    b_k    = mu_y - A_k mu_x                offset, (d_out,)
    m_k(x) = A_k x + b_k
    C_k    = S_yy - A_k S_xy                Schur complement, (d_out, d_out)

and the component's responsibility for ``x`` is its posterior under the
input marginal::

    l_k(x) = log pi_k + log N(x; mu_x, S_xx)
           = c_k - 1/2 |L_k^-1 (x - mu_x)|^2,   L_k L_k^T = S_xx (Cholesky)
    c_k    = log pi_k - d_in/2 log(2 pi) - sum_i log (L_k)_ii
    h_k(x) = exp(l_k - max_j l_j) / sum_j exp(l_j - max_j l_j)    (log-sum-exp)

The regression (GMR) is the mixture of the component conditionals::

    E[y | x]   = sum_k h_k(x) m_k(x)
    Cov[y | x] = sum_k h_k(x) (C_k + (m_k - m)(m_k - m)^T),   m = E[y | x]
    dE[y|x]/dx = sum_k h_k A_k + sum_k h_k (m_k - m) g_k^T,   g_k = -S_xx^-1 (x - mu_x)

(the covariance by the law of total covariance; the Jacobian from
``dh_k/dx = h_k (g_k - sum_j h_j g_j)``).

Choices:

- Responsibilities by log-sum-exp, never by ratios of densities: far from
  every component all densities underflow to 0 and ``0/0`` would give NaN.
  With logs the responsibility goes to the component of largest ``l_k`` (the
  nearest in Mahalanobis distance, counting its weight and volume), and the
  prediction becomes that component's line ``A_k x + b_k``: the learned DS
  keeps extrapolating linearly instead of failing.
- :class:`GMRConditional` packs everything a query needs into one matrix and
  one vector: per component, the whitening rows ``L_k^-1 / sqrt 2``, the
  regression rows ``A_k`` and a constant row equal to 1. A query is one
  matrix-vector product, a block sum of squares (one more product with a 0/1
  matrix), the log-sum-exp and one weighted sum over the components, whose
  constant rows give the sum of the responsibilities in the same product:
  about ten numpy calls, some 10-20 us for ``K <= 8``, ``D <= 7``
  (``benchmarks/bench_gmr.py``). :func:`gmr_direct` is the slow reference
  from the definition (scipy densities, a solve per component per call) that
  the fast path is tested against.
- A query is checked once per call: its shape, and ``max_i |x_i| <=
  x_limit`` (``abs`` and ``argmax``, two cheap calls that cannot overflow;
  NaN fails the comparison, and ``argmax`` finds a NaN first).
  :attr:`GMRConditional.x_limit`, about ``1e140`` times the smallest input
  standard deviation, keeps every square in the log-likelihoods finite, so
  no query that passes can overflow into NaN.
- :func:`fit_gmm` uses scikit-learn's ``GaussianMixture`` (the optional
  ``learning`` extra) with full covariances; fitted models are plain arrays
  (:class:`GaussianMixtureModel`) that serialise to JSON lists, never pickles,
  and need no scikit-learn to be evaluated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np
from scipy.linalg import cho_solve, solve_triangular

from handoverkit.errors import ConfigError, InputError, NotAvailableError

__all__ = [
    "CRITERIA",
    "GMRConditional",
    "GaussianMixtureModel",
    "fit_gmm",
    "gmr_direct",
]

CRITERIA: dict[str, str] = {
    "bic": "Bayesian information criterion, -2 log L + p log n (Schwarz 1978)",
    "aic": "Akaike information criterion, -2 log L + 2 p",
}
"""Model-selection criteria :func:`fit_gmm` accepts for choosing ``K``, with their formula.

``L`` is the fitted likelihood, ``n`` the number of samples and ``p`` the free
parameters of a full-covariance mixture, ``(K - 1) + K D + K D (D + 1) / 2``.
"""

WEIGHT_SUM_TOL = 1e-9
"""Largest accepted ``|sum_k pi_k - 1|`` of a :class:`GaussianMixtureModel`."""

_SYM_RTOL = 1e-9  # accepted |S - S^T| relative to max |S| of a covariance
_LOG_2PI = math.log(2.0 * math.pi)
_R_LIMIT = 1e140  # largest whitened residual a query may produce (its square sums stay finite)
_MODEL_KEYS = ("weights", "means", "covariances")


# --------------------------------------------------------------------------- the model


def _float_array(owner: str, name: str, value: object, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{owner}.{name}: expected a {ndim}-D array of numbers, got {value!r}"
        ) from None
    if arr.ndim != ndim:
        raise ConfigError(f"{owner}.{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{owner}.{name}: expected finite values, got {arr!r}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class GaussianMixtureModel:
    """A full-covariance Gaussian mixture over ``D`` dims, as plain arrays.

    Attributes:
        weights: ``pi_k``, shape ``(K,)``; each >= 0, summing to 1 within
            :data:`WEIGHT_SUM_TOL` (stored as given, so a round trip through
            :meth:`to_dict` is exact; GMR's responsibilities are normalised anyway).
        means: ``mu_k``, shape ``(K, D)``.
        covariances: ``S_k``, shape ``(K, D, D)``; each symmetric (within a
            relative 1e-9, stored exactly symmetrised) and positive definite.

    All three are stored read-only, in the units of the data the model was
    fitted to.

    Raises:
        ConfigError: a shape, a weight or a covariance breaks the above (the
            message names the field and the component).
    """

    weights: np.ndarray  # (K,), sums to 1
    means: np.ndarray  # (K, D), data units
    covariances: np.ndarray  # (K, D, D), data units squared, SPD

    def __post_init__(self) -> None:
        o = "GaussianMixtureModel"
        w = _float_array(o, "weights", self.weights, 1)
        mu = _float_array(o, "means", self.means, 2)
        cov = _float_array(o, "covariances", self.covariances, 3)
        k = w.shape[0]
        if k < 1:
            raise ConfigError(f"{o}.weights: expected at least one component, got none")
        d = mu.shape[1]
        if mu.shape != (k, d) or d < 1:
            raise ConfigError(f"{o}.means: expected shape ({k}, D) with D >= 1, got {mu.shape}")
        if cov.shape != (k, d, d):
            raise ConfigError(f"{o}.covariances: expected shape ({k}, {d}, {d}), got {cov.shape}")
        if np.any(w < 0.0):
            raise ConfigError(f"{o}.weights: expected every weight >= 0, got {w.tolist()}")
        total = float(w.sum())
        if abs(total - 1.0) > WEIGHT_SUM_TOL:
            raise ConfigError(
                f"{o}.weights: expected a sum of 1 (within {WEIGHT_SUM_TOL:g}), got {total!r}"
            )
        for i in range(k):
            s = cov[i]
            scale = float(np.max(np.abs(s)))
            if float(np.max(np.abs(s - s.T))) > _SYM_RTOL * scale:
                raise ConfigError(f"{o}.covariances[{i}]: expected a symmetric matrix, got {s!r}")
            try:
                np.linalg.cholesky(s)
            except np.linalg.LinAlgError:
                eig = np.linalg.eigvalsh(0.5 * (s + s.T))
                raise ConfigError(
                    f"{o}.covariances[{i}]: expected a positive definite matrix, "
                    f"its eigenvalues are {eig.tolist()}"
                ) from None
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
        cov.flags.writeable = False
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "means", mu)
        object.__setattr__(self, "covariances", cov)

    @property
    def n_components(self) -> int:
        """``K``."""
        return int(self.weights.shape[0])

    @property
    def n_dims(self) -> int:
        """``D``."""
        return int(self.means.shape[1])

    def to_dict(self) -> dict[str, Any]:
        """Plain nested lists of floats (JSON-friendly; no pickle)."""
        return {
            "weights": self.weights.tolist(),
            "means": self.means.tolist(),
            "covariances": self.covariances.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GaussianMixtureModel:
        """Inverse of :meth:`to_dict`; raises ConfigError on missing, unknown or bad content."""
        if not isinstance(data, Mapping):
            raise ConfigError(
                f"GaussianMixtureModel: expected a mapping, got {type(data).__name__}"
            )
        missing = [key for key in _MODEL_KEYS if key not in data]
        unknown = sorted(set(data) - set(_MODEL_KEYS))
        if missing or unknown:
            raise ConfigError(
                f"GaussianMixtureModel: expected keys {list(_MODEL_KEYS)}, "
                f"missing {missing}, unknown {unknown}"
            )
        return cls(weights=data["weights"], means=data["means"], covariances=data["covariances"])

    def log_pdf(self, points: np.ndarray) -> np.ndarray:
        """``log p(z) = log sum_k pi_k N(z; mu_k, S_k)`` of points ``(n, D)`` (or one ``(D,)``).

        Returns:
            Shape ``(n,)`` (a float array of shape ``()`` for one point).

        Raises:
            InputError: points of the wrong shape or not finite.
        """
        z = _points("GaussianMixtureModel.log_pdf", points, self.n_dims)
        chol = np.linalg.cholesky(self.covariances)  # (K, D, D)
        resid = z[None, :, :] - self.means[:, None, :]  # (K, n, D)
        white = np.linalg.solve(chol, np.swapaxes(resid, 1, 2))  # (K, D, n)
        log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        with np.errstate(divide="ignore"):
            log_w = np.log(self.weights)
        log_comp = (log_w - 0.5 * (self.n_dims * _LOG_2PI + log_det))[:, None] - 0.5 * np.sum(
            white * white, axis=1
        )  # (K, n)
        top = log_comp.max(axis=0)
        out = top + np.log(np.exp(log_comp - top).sum(axis=0))
        return out[0] if np.ndim(points) == 1 else out

    def pdf(self, points: np.ndarray) -> np.ndarray:
        """``p(z)`` of points ``(n, D)`` (or one ``(D,)``); ``exp`` of :meth:`log_pdf`."""
        return np.exp(self.log_pdf(points))

    def conditional(self, input_dims: Sequence[int], output_dims: Sequence[int]) -> GMRConditional:
        """The precomputed regression ``E[y | x]``, ``x = z[input_dims]``, ``y = z[output_dims]``.

        Dims in neither set are marginalised out. See :class:`GMRConditional`.
        """
        return GMRConditional(self, input_dims, output_dims)


def _points(owner: str, points: object, d: int) -> np.ndarray:
    try:
        z = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{owner}: expected points of shape (n, {d}), got {points!r}") from None
    if z.ndim == 1:
        z = z[None, :]
    if z.ndim != 2 or z.shape[1] != d:
        raise InputError(f"{owner}: expected points of shape (n, {d}) or ({d},), got {z.shape}")
    if not np.all(np.isfinite(z)):
        raise InputError(f"{owner}: expected finite points, got NaN or inf")
    return z


def _dims(
    model: GaussianMixtureModel, input_dims: object, output_dims: object
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Validated ``(input_dims, output_dims)`` as tuples of ints; ConfigError naming the fault."""
    d = model.n_dims
    out: list[tuple[int, ...]] = []
    for name, dims in (("input_dims", input_dims), ("output_dims", output_dims)):
        try:
            items = list(dims)  # type: ignore[call-overload]
        except TypeError:
            raise ConfigError(f"GMR {name}: expected a sequence of ints, got {dims!r}") from None
        ok = all(isinstance(i, int | np.integer) and not isinstance(i, bool) for i in items)
        if not ok:
            raise ConfigError(f"GMR {name}: expected a sequence of ints, got {dims!r}")
        idx = tuple(int(i) for i in items)
        if not idx:
            raise ConfigError(f"GMR {name}: expected at least one dim, got none")
        if len(set(idx)) != len(idx):
            raise ConfigError(f"GMR {name}: expected distinct dims, got {list(idx)}")
        bad = [i for i in idx if not 0 <= i < d]
        if bad:
            raise ConfigError(
                f"GMR {name}: expected dims in [0, {d}) for a {d}-D model, got {list(idx)}"
            )
        out.append(idx)
    both = sorted(set(out[0]) & set(out[1]))
    if both:
        raise ConfigError(f"GMR input_dims and output_dims overlap in dims {both}")
    return out[0], out[1]


# --------------------------------------------------------------------------- the fast regression


class GMRConditional:
    """``E[y | x]`` of a Gaussian mixture, precomputed for fixed input and output dims.

    Per component it holds the Cholesky factor's inverse of ``S_xx``, the log
    normalisation ``c_k``, the regression ``A_k``, ``b_k`` and the conditional
    covariance ``C_k`` (module docstring), packed for one matrix product per
    query.

    Args:
        model: the mixture.
        input_dims: the dims of ``x``, distinct, in ``[0, D)``.
        output_dims: the dims of ``y``, distinct, in ``[0, D)``, none of them an input.

    Attributes:
        input_dims, output_dims: as given, tuples.
        d_in, d_out: their lengths.
        n_components: ``K``.
        regression: ``A_k``, ``(K, d_out, d_in)``.
        offsets: ``b_k``, ``(K, d_out)``.
        conditional_covariances: ``C_k``, ``(K, d_out, d_out)``.
        x_limit: largest ``|x_i|`` a query may have (module docstring).

    Raises:
        ConfigError: dims empty, repeated, out of range or overlapping.
    """

    def __init__(
        self, model: GaussianMixtureModel, input_dims: Sequence[int], output_dims: Sequence[int]
    ) -> None:
        if not isinstance(model, GaussianMixtureModel):
            raise ConfigError(
                f"GMRConditional.model: expected a GaussianMixtureModel, got {type(model).__name__}"
            )
        i_dims, o_dims = _dims(model, input_dims, output_dims)
        self.input_dims: tuple[int, ...] = i_dims
        self.output_dims: tuple[int, ...] = o_dims
        self.d_in = d_in = len(i_dims)
        self.d_out = d_out = len(o_dims)
        self.n_components = k = model.n_components
        ii, oo = np.array(i_dims), np.array(o_dims)
        mu_x, mu_y = model.means[:, ii], model.means[:, oo]
        s = model.covariances
        s_xx, s_xy, s_yy = s[:, ii][:, :, ii], s[:, ii][:, :, oo], s[:, oo][:, :, oo]

        white = np.empty((k, d_in, d_in))  # L_k^-1
        precision = np.empty((k, d_in, d_in))  # S_xx^-1
        a = np.empty((k, d_out, d_in))
        c_cond = np.empty((k, d_out, d_out))
        log_norm = np.empty(k)
        with np.errstate(divide="ignore"):
            log_w = np.log(model.weights)  # a zero weight is -inf: never responsible
        for j in range(k):
            chol = np.linalg.cholesky(s_xx[j])
            white[j] = solve_triangular(chol, np.eye(d_in), lower=True)
            precision[j] = white[j].T @ white[j]
            a[j] = cho_solve((chol, True), s_xy[j]).T
            cj = s_yy[j] - a[j] @ s_xy[j]
            c_cond[j] = 0.5 * (cj + cj.T)
            log_norm[j] = log_w[j] - 0.5 * d_in * _LOG_2PI - float(np.log(np.diag(chol)).sum())
        b = mu_y - np.einsum("koi,ki->ko", a, mu_x)

        # The packed layout of one query, ``z = _stack @ x + _shift``, per component k:
        # d_in rows L_k^-1 / sqrt 2 (whitened residuals, so a block's sum of squares is
        # c_k - l_k), then d_out rows A_k (z = m_k(x)), then a zero row with shift 1
        # (z = 1, so one product with the responsibilities gives both sum_k e_k m_k and
        # sum_k e_k). ``_square_sum`` sums each block of squared residuals (0/1 matrix).
        half_white = white * math.sqrt(0.5)
        width = d_in + d_out + 1
        stack = np.zeros((k, width, d_in))
        shift = np.zeros((k, width))
        stack[:, :d_in] = half_white
        shift[:, :d_in] = -np.einsum("kij,kj->ki", half_white, mu_x)
        stack[:, d_in : d_in + d_out] = a
        shift[:, d_in : d_in + d_out] = b
        shift[:, -1] = 1.0
        square_sum = np.zeros((k, width, k))
        for j in range(k):
            square_sum[j, :d_in, j] = 1.0
        self._stack = stack.reshape(k * width, d_in)
        self._shift = shift.reshape(k * width)
        self._square_sum = square_sum.reshape(k * width, k)
        self._width = width
        self._log_norm = log_norm
        self._precision_stack = precision.reshape(k * d_in, d_in)
        self._precision_mu = np.einsum("kij,kj->ki", precision, mu_x)  # (K, d_in)
        self._x_shape = (d_in,)
        # |row . x| <= |row|_1 max_i |x_i|: below x_limit no whitened residual exceeds _R_LIMIT
        row_gain = float(np.abs(half_white).sum(axis=2).max())
        shift_max = float(np.abs(shift[:, :d_in]).max())
        self.x_limit = float(max(_R_LIMIT - shift_max, 0.0) / row_gain)

        self.regression = a
        self.offsets = b
        self.conditional_covariances = c_cond
        for arr in (
            self._stack,
            self._shift,
            self._square_sum,
            self._log_norm,
            self._precision_stack,
            self._precision_mu,
            a,
            b,
            c_cond,
        ):
            arr.flags.writeable = False

    # -- one query ---------------------------------------------------------------------

    def predict(self, x: np.ndarray) -> np.ndarray:
        """``E[y | x]`` for one input, shape ``(d_out,)``.

        The fast path of the 1 kHz loop: about ten numpy calls on the packed
        arrays, written out here rather than shared with the other methods.

        Args:
            x: the input, ``(d_in,)``, in the order of ``input_dims``.

        Raises:
            InputError: ``x`` of the wrong shape, not finite, or beyond :attr:`x_limit`.
        """
        v = np.asarray(x, dtype=float)
        a = np.abs(v)
        if v.shape != self._x_shape or not a[a.argmax()] <= self.x_limit:  # NaN fails too
            self._raise_bad_query(v)
        z = self._stack @ v + self._shift
        log_h = self._log_norm - (z * z) @ self._square_sum
        e = np.exp(log_h - log_h[log_h.argmax()])
        s = e @ z.reshape(self.n_components, self._width)
        return s[self.d_in : -1] * (1.0 / s[-1])

    def responsibilities(self, x: np.ndarray) -> np.ndarray:
        """``h_k(x)``, shape ``(K,)``, summing to 1."""
        e, _ = self._terms(self._check(x))
        return e / e.sum()

    def predict_covariance(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(E[y | x], Cov[y | x])``, shapes ``(d_out,)`` and ``(d_out, d_out)``."""
        e, m = self._terms(self._check(x))
        h = e / e.sum()
        mean = h @ m
        dev = m - mean
        cov = np.tensordot(h, self.conditional_covariances, axes=1) + (dev.T * h) @ dev
        return mean, 0.5 * (cov + cov.T)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """``d E[y | x] / dx``, analytic, shape ``(d_out, d_in)`` (module docstring)."""
        v = self._check(x)
        e, m = self._terms(v)
        h = e / e.sum()
        dev = m - h @ m
        g = self._precision_mu - (self._precision_stack @ v).reshape(self.n_components, self.d_in)
        return np.tensordot(h, self.regression, axes=1) + (dev.T * h) @ g

    def _check(self, x: object) -> np.ndarray:
        v = np.asarray(x, dtype=float)
        a = np.abs(v)
        if v.shape != self._x_shape or not a[a.argmax()] <= self.x_limit:
            self._raise_bad_query(v)
        return v

    def _raise_bad_query(self, v: np.ndarray, where: str = "GMRConditional query") -> None:
        if v.shape != self._x_shape:
            raise InputError(
                f"{where}: expected shape ({self.d_in},) for input dims "
                f"{list(self.input_dims)}, got {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise InputError(f"{where}: expected finite values, got {v.tolist()}")
        raise InputError(
            f"{where}: expected |x_i| <= {self.x_limit:.3g} (far beyond every component the "
            f"log-likelihoods would overflow), got {v.tolist()}"
        )

    def _terms(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``exp(l_k - max_j l_j)`` ``(K,)`` and the component lines ``m_k(x)`` ``(K, d_out)``."""
        z = (self._stack @ v + self._shift).reshape(self.n_components, self._width)
        r = z[:, : self.d_in]
        log_h = self._log_norm - np.sum(r * r, axis=1)
        return np.exp(log_h - log_h.max()), z[:, self.d_in : -1]

    # -- many queries ------------------------------------------------------------------

    def predict_batch(self, x: np.ndarray) -> np.ndarray:
        """``E[y | x]`` for inputs ``(n, d_in)``, vectorised; shape ``(n, d_out)``.

        Raises:
            InputError: ``x`` of the wrong shape, or a row not finite or beyond
                :attr:`x_limit` (the message names the first such row).
        """
        v = np.asarray(x, dtype=float)
        if v.ndim != 2 or v.shape[1] != self.d_in:
            raise InputError(
                f"GMRConditional.predict_batch: expected shape (n, {self.d_in}), got {v.shape}"
            )
        ok = np.abs(v).max(axis=1) <= self.x_limit  # NaN fails
        if not ok.all():
            bad = int(np.flatnonzero(~ok)[0])
            self._raise_bad_query(v[bad], f"GMRConditional.predict_batch row {bad}")
        n = v.shape[0]
        z = v @ self._stack.T + self._shift  # (n, K width)
        log_h = self._log_norm - (z * z) @ self._square_sum  # (n, K)
        e = np.exp(log_h - log_h.max(axis=1, keepdims=True)) if n else log_h
        s = np.einsum("nk,nkw->nw", e, z.reshape(n, self.n_components, self._width))
        return s[:, self.d_in : -1] / s[:, -1:]


# --------------------------------------------------------------------------- the reference


@overload
def gmr_direct(
    model: GaussianMixtureModel,
    x: np.ndarray,
    input_dims: Sequence[int],
    output_dims: Sequence[int],
    *,
    return_covariance: Literal[False] = ...,
) -> np.ndarray: ...


@overload
def gmr_direct(
    model: GaussianMixtureModel,
    x: np.ndarray,
    input_dims: Sequence[int],
    output_dims: Sequence[int],
    *,
    return_covariance: Literal[True],
) -> tuple[np.ndarray, np.ndarray]: ...


def gmr_direct(
    model: GaussianMixtureModel,
    x: np.ndarray,
    input_dims: Sequence[int],
    output_dims: Sequence[int],
    *,
    return_covariance: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """``E[y | x]`` straight from the definition: the slow reference of :class:`GMRConditional`.

    Nothing is precomputed: each call slices the blocks, evaluates every
    component's input density with ``scipy.stats.multivariate_normal.logpdf``
    and solves ``S_xx^-1 (x - mu_x)`` with ``np.linalg.solve``. The
    responsibilities are normalised by log-sum-exp (``scipy.special``), as
    in the fast path, so far queries are finite here too.

    Args:
        model: the mixture.
        x: one input, ``(d_in,)``.
        input_dims, output_dims: as for :class:`GMRConditional`.
        return_covariance: also return ``Cov[y | x]``.

    Returns:
        ``E[y | x]`` ``(d_out,)``; with ``return_covariance``, also ``Cov[y | x]``
        ``(d_out, d_out)``.
    """
    from scipy.special import logsumexp
    from scipy.stats import multivariate_normal

    i_dims, o_dims = _dims(model, input_dims, output_dims)
    ii, oo = np.ix_(i_dims, i_dims), np.ix_(o_dims, i_dims)
    v = np.asarray(x, dtype=float)
    if v.shape != (len(i_dims),) or not np.all(np.isfinite(v)):
        raise InputError(f"gmr_direct: expected {len(i_dims)} finite inputs, got {v!r}")
    log_p = np.empty(model.n_components)
    means = np.empty((model.n_components, len(o_dims)))
    covs = np.empty((model.n_components, len(o_dims), len(o_dims)))
    for k in range(model.n_components):
        mu, s = model.means[k], model.covariances[k]
        mu_x, mu_y = mu[list(i_dims)], mu[list(o_dims)]
        s_xx, s_yx, s_yy = s[ii], s[oo], s[np.ix_(o_dims, o_dims)]
        with np.errstate(divide="ignore"):
            log_p[k] = np.log(model.weights[k]) + multivariate_normal.logpdf(v, mu_x, s_xx)
        means[k] = mu_y + s_yx @ np.linalg.solve(s_xx, v - mu_x)
        covs[k] = s_yy - s_yx @ np.linalg.solve(s_xx, s_yx.T)
    h = np.exp(log_p - logsumexp(log_p))
    mean = h @ means
    if not return_covariance:
        return mean
    dev = means - mean
    cov = np.einsum("k,kij->ij", h, covs) + np.einsum("k,ki,kj->ij", h, dev, dev)
    return mean, cov


# --------------------------------------------------------------------------- fitting


def fit_gmm(
    data: np.ndarray,
    *,
    n_components: int | None = None,
    max_components: int = 8,
    seed: int = 0,
    criterion: str = "bic",
    reg_covar: float = 1e-6,
    n_init: int = 1,
) -> GaussianMixtureModel:
    """A full-covariance Gaussian mixture fitted to ``data`` by EM (scikit-learn).

    With ``n_components=None`` the number of components is chosen by the
    ``criterion`` over ``K = 1 .. min(max_components, n_samples)``: the ``K``
    of least BIC, ``-2 log L + p log n`` (or AIC, ``-2 log L + 2 p``; see
    :data:`CRITERIA`), with ``p = (K - 1) + K D + K D (D + 1) / 2`` free
    parameters. BIC's ``log n`` penalty favours the fewest components that
    explain the data; ties go to the smaller ``K``.

    Args:
        data: samples ``(n_samples, n_dims)``, finite; at least ``n_dims + 1``
            samples and at least ``n_components`` of them.
        n_components: ``K``; ``None`` chooses it by ``criterion``.
        max_components: the largest ``K`` tried when choosing, >= 1.
        seed: ``random_state`` of the k-means initialisation: equal seeds and
            data give identical models.
        criterion: ``"bic"`` or ``"aic"``.
        reg_covar: added to every covariance's diagonal (data units squared),
            >= 0; keeps the covariances positive definite.
        n_init: EM restarts per ``K``, the best likelihood kept, >= 1.

    Returns:
        The fitted :class:`GaussianMixtureModel`.

    Raises:
        ConfigError: a parameter out of range or an unknown criterion.
        InputError: data of the wrong shape, not finite, or too few samples.
        NotAvailableError: scikit-learn is not installed.
    """
    o = "fit_gmm"
    for name, value, lo in (("max_components", max_components, 1), ("n_init", n_init, 1)):
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= lo):
            raise ConfigError(f"{o}.{name}: expected an int >= {lo}, got {value!r}")
    if n_components is not None and not (
        isinstance(n_components, int) and not isinstance(n_components, bool) and n_components >= 1
    ):
        raise ConfigError(f"{o}.n_components: expected None or an int >= 1, got {n_components!r}")
    if not (isinstance(seed, int | np.integer) and not isinstance(seed, bool)):
        raise ConfigError(f"{o}.seed: expected an int, got {seed!r}")
    if criterion not in CRITERIA:
        raise ConfigError(f"{o}.criterion: expected one of {sorted(CRITERIA)}, got {criterion!r}")
    if not (
        isinstance(reg_covar, int | float)
        and not isinstance(reg_covar, bool)
        and math.isfinite(reg_covar)
        and reg_covar >= 0.0
    ):
        raise ConfigError(f"{o}.reg_covar: expected a finite number >= 0, got {reg_covar!r}")
    try:
        z = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{o}.data: expected an (n_samples, n_dims) array, got {data!r}") from None
    if z.ndim != 2 or z.shape[1] < 1:
        raise InputError(f"{o}.data: expected shape (n_samples, n_dims), got {z.shape}")
    n, d = z.shape
    if not np.all(np.isfinite(z)):
        rows = np.flatnonzero(~np.isfinite(z).all(axis=1))
        raise InputError(
            f"{o}.data: expected finite values, got NaN or inf in rows {rows[:10].tolist()}"
        )
    least = max(d + 1, n_components or 1)
    if n < least:
        raise InputError(
            f"{o}.data: expected at least {least} samples for {d} dims and "
            f"{n_components or 1} components, got {n}"
        )
    try:
        from sklearn.mixture import GaussianMixture  # type: ignore[import-untyped]
    except ImportError:
        raise NotAvailableError(
            'fit_gmm needs scikit-learn: pip install "handoverkit[learning]"'
        ) from None

    def fit(k: int) -> Any:
        gm = GaussianMixture(
            n_components=k,
            covariance_type="full",
            reg_covar=float(reg_covar),
            n_init=n_init,
            random_state=int(seed),
        )
        return gm.fit(z)

    if n_components is not None:
        best = fit(n_components)
    else:
        score = "bic" if criterion == "bic" else "aic"
        best, best_score = None, math.inf
        for k in range(1, min(max_components, n) + 1):
            gm = fit(k)
            k_score = float(getattr(gm, score)(z))
            if k_score < best_score:  # strict: a tie keeps the smaller K
                best, best_score = gm, k_score
    weights = np.asarray(best.weights_, dtype=float)
    return GaussianMixtureModel(
        weights=weights / weights.sum(), means=best.means_, covariances=best.covariances_
    )
