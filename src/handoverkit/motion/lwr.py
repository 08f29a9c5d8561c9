"""Stiffness profiles by locally weighted regression (seed 001 sec. 2.2, eq. 12-16).

A profile ``y(x)`` over time or phase ``x`` blends ``K`` local lines with
normalised Gaussian weights:

    phi~_k(x) = exp(-(x - c_k)^2 / (2 sigma_k^2))                 (eq. 12)
    phi_k(x)  = phi~_k(x) / sum_i phi~_i(x)                         (eq. 13)
    y(x)      = sum_k phi_k(x) * (a_k (x - c_k) + b_k)              (eq. 15)

with centre ``c_k``, width ``sigma_k``, slope ``a_k`` and offset ``b_k``. Each
line is written about its own centre, so ``b_k`` is the line's value at
``c_k`` (a stiffness, N/m for ``K_p``): moving a centre carries its line with
it, and an offset changes the profile mostly near its centre. Eq. 15 as the
paper writes it, ``Y^ = sum_k W_k X A_k``, uses ``X = [x, 1]`` (intercept at
``x = 0``); both forms span the same functions for fixed centres, so a fit is
the same function either way; they differ only when an optimiser moves a
centre.

Fitting (eq. 16) chooses all slopes and offsets together to minimise the
squared error of the blended output, ``J = (Y - Y^)(Y - Y^)^T``, for centres
evenly spread over the data and widths set by where neighbours intersect.
``solver="local"`` instead fits each line alone by weighted least squares
with weights ``W_k`` (classic LWR, Atkeson et al. 1997; what DMPBBO does).

Seed 001 sec. 3.2 uses ``K = 3`` lines per profile, one profile for the
translational stiffness ``K_p`` and one for the rotational ``K_o``, and tunes
the centres and offsets: 6 numbers per profile, 12 per arm
(:class:`StiffnessProfiles`). Inputs outside the model's ``domain`` are
clamped into it, so the profile holds its end values instead of following a
line's slope past the demonstration.

In the 1 kHz loop, :class:`StiffnessEvaluator` evaluates both profiles of an
arm with one numba call (:data:`STIFFNESS_LAYOUT` packs them);
:func:`lwr_value` is its reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from handoverkit import jit
from handoverkit.errors import ConfigError, InputError

__all__ = [
    "N_BASIS_SEED001",
    "LwrModel",
    "StiffnessEvaluator",
    "StiffnessProfiles",
    "fit_lwr",
    "fit_stiffness_profiles",
    "lwr_activations",
    "lwr_centres_widths",
    "lwr_value",
    "lwr_values",
]

N_BASIS_SEED001 = 3
"""Local linear models per stiffness profile (seed 001 sec. 3.2)."""

Solver = Literal["joint", "local"]


def _floats(name: str, values: object) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigError(f"LwrModel.{name}: expected a non-empty 1-D sequence, got {arr!r}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"LwrModel.{name}: expected finite values, got {arr!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class LwrModel:
    """One LWR profile ``y(x)`` of ``K`` local lines (seed 001 eq. 12-15).

    Attributes:
        centres: ``c_k``, shape ``(K,)``, in the input's unit (s, or phase).
        widths: ``sigma_k > 0``, shape ``(K,)``, same unit as ``centres``.
        slopes: ``a_k``, shape ``(K,)``, output unit per input unit (N/m/s).
        offsets: ``b_k``, shape ``(K,)``, output unit (N/m): line ``k``'s value at ``c_k``.
        domain: ``(x_lo, x_hi)``, ``x_lo < x_hi``: inputs are clamped into it.
    """

    centres: tuple[float, ...]  # input unit (s or phase)
    widths: tuple[float, ...]  # input unit
    slopes: tuple[float, ...]  # output unit / input unit
    offsets: tuple[float, ...]  # output unit (N/m, N m/rad)
    domain: tuple[float, float]  # input unit
    _inv_two_var: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        centres = _floats("centres", self.centres)
        widths = _floats("widths", self.widths)
        slopes = _floats("slopes", self.slopes)
        offsets = _floats("offsets", self.offsets)
        n = len(centres)
        for name, values in (("widths", widths), ("slopes", slopes), ("offsets", offsets)):
            if len(values) != n:
                raise ConfigError(
                    f"LwrModel.{name}: expected {n} values (one per centre), got {len(values)}"
                )
        if min(widths) <= 0.0:
            raise ConfigError(f"LwrModel.widths: expected every width > 0, got {widths}")
        domain = _floats("domain", self.domain)
        if len(domain) != 2 or not domain[0] < domain[1]:
            raise ConfigError(
                f"LwrModel.domain: expected (x_lo, x_hi) with x_lo < x_hi, got {domain}"
            )
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "widths", widths)
        object.__setattr__(self, "slopes", slopes)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "domain", (domain[0], domain[1]))
        object.__setattr__(self, "_inv_two_var", tuple(0.5 / (w * w) for w in widths))

    @property
    def n_basis(self) -> int:
        """``K``, the number of local lines."""
        return len(self.centres)

    def value(self, x: float) -> float:
        """``y(x)`` at one input (plain floats, for the 1 kHz loop); see :func:`lwr_value`."""
        return lwr_value(self, x)

    def to_vector(self) -> np.ndarray:
        """The tunable parameters ``[c_1..c_K, b_1..b_K]``, shape ``(2K,)`` (seed 001 sec. 3.2)."""
        return np.array(self.centres + self.offsets, dtype=float)

    def from_vector(self, vector: object) -> LwrModel:
        """A copy with centres and offsets from ``vector`` (layout of :meth:`to_vector`).

        Widths, slopes and domain are kept.

        Raises:
            InputError: ``vector`` is not ``2K`` finite numbers.
        """
        v = np.asarray(vector, dtype=float)
        k = self.n_basis
        if v.shape != (2 * k,):
            raise InputError(
                f"LwrModel.from_vector: expected shape ({2 * k},) [centres, offsets], got {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise InputError(f"LwrModel.from_vector: expected finite values, got {v!r}")
        return LwrModel(
            centres=tuple(v[:k]),
            widths=self.widths,
            slopes=self.slopes,
            offsets=tuple(v[k:]),
            domain=self.domain,
        )


def lwr_value(model: LwrModel, x: float) -> float:
    """``y(x)`` of eq. 15 at one input, in plain Python floats (about 2 us).

    The exponents are shifted by their minimum before ``exp`` so that the
    normalisation of eq. 13 never divides zero by zero.

    Args:
        model: the profile.
        x: input (s or phase); clamped into ``model.domain``.

    Returns:
        The profile's value, in the output unit (N/m for ``K_p``).
    """
    lo, hi = model.domain
    if x < lo:
        x = lo
    elif x > hi:
        x = hi
    centres = model.centres
    inv = model._inv_two_var
    exponents = [(x - c) * (x - c) * s for c, s in zip(centres, inv, strict=True)]
    e_min = min(exponents)
    num = 0.0
    den = 0.0
    for e, c, a, b in zip(exponents, centres, model.slopes, model.offsets, strict=True):
        w = math.exp(e_min - e)
        den += w
        num += w * (a * (x - c) + b)
    return num / den


def _as_inputs(name: str, x: object) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim > 1:
        raise InputError(f"{name}: expected a scalar or shape (n,) inputs, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite inputs, got {arr!r}")
    return arr


def _activations(x: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Normalised weights ``phi_k(x_n)`` (eq. 12-13), shape ``(n, K)``; ``x`` shape ``(n,)``."""
    exponents = 0.5 * ((x[:, None] - centres[None, :]) / widths[None, :]) ** 2
    w = np.exp(exponents.min(axis=1, keepdims=True) - exponents)
    return w / w.sum(axis=1, keepdims=True)


def lwr_activations(model: LwrModel, x: object) -> np.ndarray:
    """The normalised weights ``phi_k(x)`` of eq. 12-13 (each row sums to 1).

    Args:
        model: the profile.
        x: inputs, scalar or shape ``(n,)``; clamped into ``model.domain``.

    Returns:
        Shape ``(n, K)`` (``(K,)`` for a scalar ``x``).

    Raises:
        InputError: ``x`` is not finite or not at most 1-D.
    """
    arr = _as_inputs("lwr_activations", x)
    xs = np.clip(np.atleast_1d(arr), *model.domain)
    phi = _activations(xs, np.asarray(model.centres), np.asarray(model.widths))
    return phi[0] if arr.ndim == 0 else phi


def lwr_values(model: LwrModel, x: object) -> np.ndarray:
    """``y(x)`` of eq. 15 at many inputs (the vectorised form of :func:`lwr_value`).

    Args:
        model: the profile.
        x: inputs, scalar or shape ``(n,)``; clamped into ``model.domain``.

    Returns:
        Values in the output unit, shape of ``x``.

    Raises:
        InputError: ``x`` is not finite or not at most 1-D.
    """
    arr = _as_inputs("lwr_values", x)
    xs = np.clip(np.atleast_1d(arr), *model.domain)
    c = np.asarray(model.centres)
    phi = _activations(xs, c, np.asarray(model.widths))
    lines = np.asarray(model.slopes) * (xs[:, None] - c) + np.asarray(model.offsets)
    y = (phi * lines).sum(axis=1)
    return y.reshape(arr.shape)


def lwr_centres_widths(
    x_lo: float, x_hi: float, n_basis: int = N_BASIS_SEED001, intersection_height: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Centres evenly spaced over ``[x_lo, x_hi]`` (both ends included) and their widths.

    Neighbouring Gaussians of eq. 12 cross at height ``intersection_height``
    midway between their centres: ``sigma = (d / 2) / sqrt(-2 ln h)`` for a
    spacing ``d``. One basis function gets ``sigma = x_hi - x_lo`` (its
    normalised weight is 1 everywhere anyway).

    Returns:
        ``(centres, widths)``, each shape ``(n_basis,)``.

    Raises:
        ConfigError: ``n_basis < 1``, ``x_lo >= x_hi`` or ``intersection_height`` not in (0, 1).
    """
    if not (isinstance(n_basis, int) and n_basis >= 1):
        raise ConfigError(f"lwr_centres_widths.n_basis: expected an int >= 1, got {n_basis!r}")
    if not (math.isfinite(x_lo) and math.isfinite(x_hi) and x_lo < x_hi):
        raise ConfigError(
            f"lwr_centres_widths: expected finite x_lo < x_hi, got ({x_lo!r}, {x_hi!r})"
        )
    if not 0.0 < intersection_height < 1.0:
        raise ConfigError(
            "lwr_centres_widths.intersection_height: expected a value in (0, 1), "
            f"got {intersection_height!r}"
        )
    centres = np.linspace(x_lo, x_hi, n_basis)
    if n_basis == 1:
        return centres, np.array([x_hi - x_lo])
    spacing = (x_hi - x_lo) / (n_basis - 1)
    sigma = 0.5 * spacing / math.sqrt(-2.0 * math.log(intersection_height))
    return centres, np.full(n_basis, sigma)


def fit_lwr(
    x: object,
    y: object,
    n_basis: int = N_BASIS_SEED001,
    *,
    intersection_height: float = 0.5,
    solver: Solver = "joint",
    regularisation: float = 0.0,
) -> LwrModel:
    """Fit an LWR profile to a demonstrated one (seed 001 eq. 12-16).

    The centres and widths come from :func:`lwr_centres_widths` over
    ``[min x, max x]``, which also becomes the model's domain; then the slopes
    and offsets are least squares:

    - ``"joint"`` (eq. 15-16 as written): all ``2K`` line parameters at once,
      minimising ``sum_n (y_n - sum_k phi_k(x_n)(a_k (x_n - c_k) + b_k))^2``.
    - ``"local"``: line ``k`` alone, minimising
      ``sum_n phi_k(x_n) (y_n - a_k (x_n - c_k) - b_k)^2`` (classic LWR).

    Both reproduce a constant or a straight line exactly.

    Args:
        x: inputs (s or phase), shape ``(n,)``; at least two distinct values,
            and ``n >= 2 * n_basis`` for ``"joint"``.
        y: demonstrated profile (N/m), shape ``(n,)``.
        n_basis: ``K``, lines in the model (3 in seed 001).
        intersection_height: where neighbouring weights cross, in (0, 1).
        solver: ``"joint"`` or ``"local"``.
        regularisation: ridge term ``lambda >= 0`` added to the normal
            equations (0: plain least squares).

    Returns:
        The fitted :class:`LwrModel`.

    Raises:
        InputError: ``x`` and ``y`` are not equal-length finite 1-D arrays,
            ``x`` has a single value, or there are too few samples.
        ConfigError: bad ``n_basis``, ``intersection_height``, ``solver`` or ``regularisation``.
    """
    xs = np.asarray(x, dtype=float)
    ys = np.asarray(y, dtype=float)
    if xs.ndim != 1 or xs.shape != ys.shape:
        raise InputError(
            f"fit_lwr: expected x and y of the same shape (n,), got {xs.shape} and {ys.shape}"
        )
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ys))):
        raise InputError("fit_lwr: expected finite x and y")
    if solver not in ("joint", "local"):
        raise ConfigError(f"fit_lwr.solver: expected 'joint' or 'local', got {solver!r}")
    if not (math.isfinite(regularisation) and regularisation >= 0.0):
        raise ConfigError(
            f"fit_lwr.regularisation: expected a finite value >= 0, got {regularisation!r}"
        )
    if xs.size < 2 or not xs.min() < xs.max():
        raise InputError("fit_lwr: expected at least two distinct inputs x")
    x_lo, x_hi = float(xs.min()), float(xs.max())
    centres, widths = lwr_centres_widths(x_lo, x_hi, n_basis, intersection_height)
    phi = _activations(xs, centres, widths)
    dx = xs[:, None] - centres[None, :]
    if solver == "joint":
        if xs.size < 2 * n_basis:
            raise InputError(
                f"fit_lwr: the joint fit needs at least {2 * n_basis} samples, got {xs.size}"
            )
        design = np.hstack([phi * dx, phi])
        theta = _least_squares(design, ys, regularisation)
        slopes, offsets = theta[:n_basis], theta[n_basis:]
    else:
        slopes = np.empty(n_basis)
        offsets = np.empty(n_basis)
        for k in range(n_basis):
            root_w = np.sqrt(phi[:, k])
            design = np.column_stack([dx[:, k], np.ones_like(xs)]) * root_w[:, None]
            slopes[k], offsets[k] = _least_squares(design, ys * root_w, regularisation)
    return LwrModel(
        centres=tuple(centres),
        widths=tuple(widths),
        slopes=tuple(slopes),
        offsets=tuple(offsets),
        domain=(x_lo, x_hi),
    )


def _least_squares(design: np.ndarray, target: np.ndarray, ridge: float) -> np.ndarray:
    if ridge > 0.0:
        gram = design.T @ design + ridge * np.eye(design.shape[1])
        return np.linalg.solve(gram, design.T @ target)
    theta, *_ = np.linalg.lstsq(design, target, rcond=None)
    return theta


@dataclass(frozen=True)
class StiffnessProfiles:
    """One arm's Cartesian stiffness ``diag(K_p, K_p, K_p, K_o, K_o, K_o)(t)`` (seed 001 sec. 3.2).

    Attributes:
        k_p: translational stiffness profile, N/m.
        k_o: rotational stiffness profile, N m/rad.
    """

    k_p: LwrModel  # N/m
    k_o: LwrModel  # N m/rad

    def __post_init__(self) -> None:
        for name in ("k_p", "k_o"):
            if not isinstance(getattr(self, name), LwrModel):
                raise ConfigError(
                    f"StiffnessProfiles.{name}: expected an LwrModel, "
                    f"got {type(getattr(self, name)).__name__}"
                )

    @property
    def n_params(self) -> int:
        """Length of :meth:`to_vector` (12 with 3 lines per profile)."""
        return 2 * (self.k_p.n_basis + self.k_o.n_basis)

    def value(self, x: float) -> tuple[float, float]:
        """``(K_p, K_o)`` at one input (s or phase), in N/m and N m/rad."""
        return lwr_value(self.k_p, x), lwr_value(self.k_o, x)

    def to_vector(self) -> np.ndarray:
        """The policy's stiffness parameters, shape ``(12,)`` for ``K = 3``.

        Layout: ``[K_p centres (3), K_p offsets (3), K_o centres (3), K_o offsets (3)]``.
        """
        return np.concatenate([self.k_p.to_vector(), self.k_o.to_vector()])

    def from_vector(self, vector: object) -> StiffnessProfiles:
        """A copy with the centres and offsets of :meth:`to_vector`'s layout.

        Raises:
            InputError: ``vector`` has the wrong shape or is not finite.
        """
        v = np.asarray(vector, dtype=float)
        if v.shape != (self.n_params,):
            raise InputError(
                f"StiffnessProfiles.from_vector: expected shape ({self.n_params},), got {v.shape}"
            )
        split = 2 * self.k_p.n_basis
        return StiffnessProfiles(
            k_p=self.k_p.from_vector(v[:split]), k_o=self.k_o.from_vector(v[split:])
        )


def fit_stiffness_profiles(
    x: object,
    k_p: object,
    k_o: object,
    n_basis: int = N_BASIS_SEED001,
    *,
    intersection_height: float = 0.5,
    solver: Solver = "joint",
    regularisation: float = 0.0,
) -> StiffnessProfiles:
    """Fit ``K_p`` (N/m) and ``K_o`` (N m/rad), each shape ``(n,)``, over inputs ``x`` (n,).

    The other arguments are those of :func:`fit_lwr`, used for both profiles.
    """
    models = [
        fit_lwr(
            x,
            y,
            n_basis,
            intersection_height=intersection_height,
            solver=solver,
            regularisation=regularisation,
        )
        for y in (k_p, k_o)
    ]
    return StiffnessProfiles(k_p=models[0], k_o=models[1])


# --------------------------------------------------------------------------- the 1 kHz form

STIFFNESS_LAYOUT = jit.Layout(
    params=(
        ("kp_domain", (2,)), ("kp_centres", ("kp",)), ("kp_inv_two_var", ("kp",)),
        ("kp_slopes", ("kp",)), ("kp_offsets", ("kp",)),
        ("ko_domain", (2,)), ("ko_centres", ("ko",)), ("ko_inv_two_var", ("ko",)),
        ("ko_slopes", ("ko",)), ("ko_offsets", ("ko",)),
    ),
)  # fmt: skip
"""The packed ``params`` of :func:`_stiffness_kernel`: both profiles of a
:class:`StiffnessProfiles`, each as five consecutive fields (``kp`` and ``ko``
lines; ``inv_two_var`` is ``1 / (2 sigma_k^2)``)."""

_KP, _KO = STIFFNESS_LAYOUT.index("kp_domain"), STIFFNESS_LAYOUT.index("ko_domain")


@jit.njit
def _profile_value(params: np.ndarray, at: np.ndarray, first: int, x: float) -> float:
    """:func:`lwr_value` of the profile whose five fields start at ``at[first]``."""
    o_dom, o_c, o_inv = at[first], at[first + 1], at[first + 2]
    o_a, o_b = at[first + 3], at[first + 4]
    n = o_inv - o_c  # the centres are (K,), followed by the 1 / (2 sigma^2)
    lo, hi = params[o_dom], params[o_dom + 1]
    if x < lo:
        x = lo
    elif x > hi:
        x = hi
    e_min = math.inf
    for k in range(n):
        d = x - params[o_c + k]
        e_min = min(e_min, d * d * params[o_inv + k])
    num = 0.0
    den = 0.0
    for k in range(n):
        d = x - params[o_c + k]
        w = math.exp(e_min - d * d * params[o_inv + k])
        den += w
        num += w * (params[o_a + k] * d + params[o_b + k])
    return num / den


@jit.njit
def _stiffness_kernel(
    params: np.ndarray, at: np.ndarray, x: float, out: np.ndarray
) -> tuple[float, float]:
    """``(K_p, K_o)`` at ``x`` (eq. 15), also written as ``out = [K_p x3, K_o x3]`` ``(6,)``."""
    k_p = _profile_value(params, at, _KP, x)
    k_o = _profile_value(params, at, _KO, x)
    for i in range(3):
        out[i] = k_p
        out[3 + i] = k_o
    return k_p, k_o


_ready = False


def _stiffness_ready() -> None:
    """Compile (or load) the kernel once per process, then freeze its types (float64 ``out``)."""
    global _ready
    if _ready:
        return
    model = LwrModel((0.0, 0.5, 1.0), (0.2, 0.2, 0.2), (0.0, 0.0, 0.0), (1.0, 2.0, 3.0), (0.0, 1.0))
    ev = StiffnessEvaluator(StiffnessProfiles(model, model), compiled=False)
    _stiffness_kernel(ev._vec, ev._at, 0.5, np.zeros(6))
    if hasattr(_stiffness_kernel, "disable_compile"):  # a numba dispatcher, not the function
        _stiffness_kernel.disable_compile()
    _ready = True


jit.on_warm_up(_stiffness_ready)


def _pack_profiles(profiles: StiffnessProfiles, params: np.ndarray, at: np.ndarray) -> None:
    """Write both profiles into ``params`` (:data:`STIFFNESS_LAYOUT`)."""
    sizes = {"kp": profiles.k_p.n_basis, "ko": profiles.k_o.n_basis}
    v = STIFFNESS_LAYOUT.views("params", params, at, **sizes)
    for prefix, model in (("kp", profiles.k_p), ("ko", profiles.k_o)):
        v[f"{prefix}_domain"][:] = model.domain
        v[f"{prefix}_centres"][:] = model.centres
        v[f"{prefix}_inv_two_var"][:] = model._inv_two_var
        v[f"{prefix}_slopes"][:] = model.slopes
        v[f"{prefix}_offsets"][:] = model.offsets


class StiffnessEvaluator:
    """A :class:`StiffnessProfiles` evaluated at one input per tick, for a 1 kHz loop.

    :meth:`diagonal_into` writes the Cartesian stiffness diagonal ``[K_p x3,
    K_o x3]`` at ``x`` (eq. 15 for both profiles) into a caller's vector and
    returns ``(K_p, K_o)``: with ``compiled``, one numba call on both profiles
    packed as :data:`STIFFNESS_LAYOUT` says (about 1 us); otherwise
    :func:`lwr_value` twice, the reference, which it equals to round-off.

    Args:
        profiles: the two profiles.
        compiled: use the numba kernel (``None``: :data:`handoverkit.jit.ENABLED`);
            ``False`` runs :func:`lwr_value`.
    """

    def __init__(self, profiles: StiffnessProfiles, *, compiled: bool | None = None) -> None:
        if not isinstance(profiles, StiffnessProfiles):
            raise ConfigError(
                "StiffnessEvaluator.profiles: expected StiffnessProfiles, "
                f"got {type(profiles).__name__}"
            )
        self.profiles = profiles
        self.compiled = jit.use_compiled(compiled)
        if self.compiled:
            _stiffness_ready()
        sizes = {"kp": profiles.k_p.n_basis, "ko": profiles.k_o.n_basis}
        self._at = STIFFNESS_LAYOUT.offsets(**sizes)
        self._vec = np.zeros(STIFFNESS_LAYOUT.size("params", **sizes))
        _pack_profiles(profiles, self._vec, self._at)

    def value(self, x: float) -> tuple[float, float]:
        """``(K_p, K_o)`` at ``x``, N/m and N m/rad (:meth:`StiffnessProfiles.value`)."""
        return self.profiles.value(x)

    def diagonal_into(self, x: float, out: np.ndarray) -> tuple[float, float]:
        """Write ``[K_p, K_p, K_p, K_o, K_o, K_o]`` at ``x`` into ``out`` and return ``(K_p, K_o)``.

        Args:
            x: input (s or phase), a float; clamped into each profile's domain.
            out: a float64 vector of shape ``(6,)``, written.

        Raises:
            InputError: ``out`` is not an array of shape ``(6,)``.
        """
        if not (type(out) is np.ndarray and out.shape == (6,)):
            raise InputError("StiffnessEvaluator.diagonal_into: out expected shape (6,)")
        if self.compiled:
            try:
                return _stiffness_kernel(self._vec, self._at, x, out)
            except TypeError:  # an x or out of a type the kernel was not compiled for
                pass
        k_p, k_o = lwr_value(self.profiles.k_p, x), lwr_value(self.profiles.k_o, x)
        out[:] = (k_p, k_p, k_p, k_o, k_o, k_o)
        return k_p, k_o
