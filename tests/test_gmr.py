"""GMM fitting and the fast GMR conditional (seed 000 V-A, eq. 8-10): exactness, fits, errors."""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from handoverkit.errors import ConfigError, HandoverError, InputError, NotAvailableError
from handoverkit.motion.gmr import (
    CRITERIA,
    GaussianMixtureModel,
    GMRConditional,
    fit_gmm,
    gmr_direct,
)

# (K, D, input dims, output dims); dims in neither set are marginalised out
SPLITS = [
    (1, 2, [0], [1]),
    (2, 2, [1], [0]),
    (3, 3, [0, 1], [2]),
    (4, 5, [2, 0], [1, 4]),
    (5, 6, [1, 3, 5], [0]),
    (6, 4, [3], [0, 1, 2]),
    (8, 7, [0, 1, 2], [3, 4, 5, 6]),
]


def random_model(rng: np.random.Generator, k: int, d: int) -> GaussianMixtureModel:
    """Well-conditioned random mixture: means spread over a few units, covariances B B^T + 0.2 I."""
    b = rng.normal(size=(k, d, d))
    covariances = b @ np.swapaxes(b, 1, 2) / d + 0.2 * np.eye(d)
    weights = rng.uniform(0.2, 1.0, size=k)
    return GaussianMixtureModel(weights / weights.sum(), 3.0 * rng.normal(size=(k, d)), covariances)


def component_line(model: GaussianMixtureModel, k: int, i_dims, o_dims, x: np.ndarray):
    """``mu_y + S_yx S_xx^-1 (x - mu_x)`` of component ``k`` alone."""
    s, mu = model.covariances[k], model.means[k]
    s_xx, s_yx = s[np.ix_(i_dims, i_dims)], s[np.ix_(o_dims, i_dims)]
    return mu[o_dims] + s_yx @ np.linalg.solve(s_xx, x - mu[i_dims])


def log_joint_inputs(model: GaussianMixtureModel, i_dims, x: np.ndarray) -> np.ndarray:
    """``log pi_k + log N(x; mu_x, S_xx)`` per component, by scipy."""
    return np.array(
        [
            math.log(model.weights[k])
            + multivariate_normal.logpdf(
                x, model.means[k, i_dims], model.covariances[k][np.ix_(i_dims, i_dims)]
            )
            for k in range(model.n_components)
        ]
    )


def near_queries(rng, model: GaussianMixtureModel, i_dims, n: int) -> np.ndarray:
    """Inputs about the components' means, within a few standard deviations."""
    k = rng.integers(model.n_components, size=n)
    return model.means[k][:, i_dims] + 1.5 * rng.normal(size=(n, len(i_dims)))


# --------------------------------------------------------------------------- exactness


@pytest.mark.parametrize(("k", "d", "i_dims", "o_dims"), SPLITS)
def test_predict_equals_the_direct_definition(k, d, i_dims, o_dims) -> None:
    rng = np.random.default_rng(k * 10 + d)
    for _ in range(3):
        model = random_model(rng, k, d)
        cond = model.conditional(i_dims, o_dims)
        for x in near_queries(rng, model, i_dims, 20):
            np.testing.assert_allclose(
                cond.predict(x), gmr_direct(model, x, i_dims, o_dims), rtol=1e-10, atol=1e-10
            )


@pytest.mark.parametrize(("k", "d", "i_dims", "o_dims"), SPLITS)
def test_far_queries_follow_the_nearest_components_line(k, d, i_dims, o_dims) -> None:
    """Where every density underflows, the answer is the line of the most likely component."""
    rng = np.random.default_rng(100 + k * 10 + d)
    model = random_model(rng, k, d)
    cond = model.conditional(i_dims, o_dims)
    for scale in (1e3, 1e5, 1e8):
        for _ in range(5):
            x = scale * rng.normal(size=len(i_dims))
            nearest = int(np.argmax(log_joint_inputs(model, i_dims, x)))
            expected = component_line(model, nearest, i_dims, o_dims, x)
            got = cond.predict(x)
            assert np.all(np.isfinite(got))
            np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * scale)
            np.testing.assert_allclose(
                got, gmr_direct(model, x, i_dims, o_dims), rtol=1e-10, atol=1e-10 * scale
            )
            h = cond.responsibilities(x)
            assert h[nearest] == pytest.approx(1.0, abs=1e-12)
    # the naive ratio of densities has nothing to normalise there: 0/0
    x = np.full(len(i_dims), 1e5)
    dens = [
        multivariate_normal.pdf(
            x, model.means[j, i_dims], model.covariances[j][np.ix_(i_dims, i_dims)]
        )
        for j in range(k)
    ]
    assert not any(dens)


@pytest.mark.parametrize(("k", "d", "i_dims", "o_dims"), SPLITS)
def test_predict_batch_equals_a_loop_of_predict(k, d, i_dims, o_dims) -> None:
    rng = np.random.default_rng(200 + k)
    model = random_model(rng, k, d)
    cond = model.conditional(i_dims, o_dims)
    x = np.concatenate(
        [near_queries(rng, model, i_dims, 50), 1e4 * rng.normal(size=(5, len(i_dims)))]
    )
    loop = np.array([cond.predict(row) for row in x])
    np.testing.assert_allclose(cond.predict_batch(x), loop, rtol=1e-12, atol=1e-9)
    assert cond.predict_batch(np.empty((0, len(i_dims)))).shape == (0, len(o_dims))


@pytest.mark.parametrize(("k", "d", "i_dims", "o_dims"), SPLITS)
def test_responsibilities_and_covariance_equal_the_definition(k, d, i_dims, o_dims) -> None:
    rng = np.random.default_rng(300 + k)
    model = random_model(rng, k, d)
    cond = model.conditional(i_dims, o_dims)
    for x in near_queries(rng, model, i_dims, 10):
        log_p = log_joint_inputs(model, i_dims, x)
        h = cond.responsibilities(x)
        assert h.sum() == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(h, np.exp(log_p - np.logaddexp.reduce(log_p)), atol=1e-12)
        mean, cov = cond.predict_covariance(x)
        ref_mean, ref_cov = gmr_direct(model, x, i_dims, o_dims, return_covariance=True)
        np.testing.assert_allclose(mean, ref_mean, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(cov, ref_cov, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(cov, cov.T)
        assert np.linalg.eigvalsh(cov).min() > 0.0


@pytest.mark.parametrize(("k", "d", "i_dims", "o_dims"), SPLITS)
def test_jacobian_matches_central_differences(k, d, i_dims, o_dims) -> None:
    rng = np.random.default_rng(400 + k)
    model = random_model(rng, k, d)
    cond = model.conditional(i_dims, o_dims)
    step = 1e-5
    for x in near_queries(rng, model, i_dims, 8):
        jac = cond.jacobian(x)
        assert jac.shape == (len(o_dims), len(i_dims))
        fd = np.empty_like(jac)
        for i in range(len(i_dims)):
            dx = np.zeros(len(i_dims))
            dx[i] = step
            fd[:, i] = (cond.predict(x + dx) - cond.predict(x - dx)) / (2.0 * step)
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6)


def test_jacobian_far_away_is_the_nearest_components_regression_matrix() -> None:
    rng = np.random.default_rng(5)
    model = random_model(rng, 4, 3)
    cond = model.conditional([0], [1, 2])
    x = np.array([1e4])
    nearest = int(np.argmax(log_joint_inputs(model, [0], x)))
    np.testing.assert_allclose(cond.jacobian(x), cond.regression[nearest], rtol=1e-12)


# --------------------------------------------------------------------------- known answers


def linear_gaussian(rng: np.random.Generator):
    """``x ~ N(m_x, S_x)``, ``y = B x + c + e``, ``e ~ N(0, R)``: 2 inputs, 3 outputs."""
    m_x = np.array([0.5, -1.0])
    l_x = np.array([[1.0, 0.0], [0.4, 0.6]])
    s_x = l_x @ l_x.T
    b_mat = np.array([[1.0, -2.0], [0.5, 0.3], [0.0, 1.5]])
    c = np.array([0.2, -0.1, 3.0])
    l_r = np.array([[0.3, 0.0, 0.0], [0.1, 0.2, 0.0], [0.0, -0.05, 0.1]])
    r = l_r @ l_r.T
    return m_x, s_x, l_x, b_mat, c, r, l_r


def test_one_gaussian_conditions_to_its_exact_linear_regression() -> None:
    """For a joint Gaussian, E[y|x] = B x + c, Cov[y|x] = R and dE/dx = B, at every x."""
    m_x, s_x, _, b_mat, c, r, _ = linear_gaussian(np.random.default_rng(0))
    mean = np.concatenate([m_x, b_mat @ m_x + c])
    cov = np.block([[s_x, s_x @ b_mat.T], [b_mat @ s_x, b_mat @ s_x @ b_mat.T + r]])
    cond = GaussianMixtureModel(np.ones(1), mean[None], cov[None]).conditional([0, 1], [2, 3, 4])
    for x in np.random.default_rng(1).normal(scale=5.0, size=(20, 2)):
        np.testing.assert_allclose(cond.predict(x), b_mat @ x + c, rtol=1e-12, atol=1e-12)
        _, c_cond = cond.predict_covariance(x)
        np.testing.assert_allclose(c_cond, r, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(cond.jacobian(x), b_mat, rtol=1e-12, atol=1e-12)


def test_a_fitted_single_gaussian_is_ordinary_least_squares() -> None:
    """With K = 1 and no regularisation, GMR's line is the OLS fit with intercept, exactly."""
    rng = np.random.default_rng(2)
    m_x, _, l_x, b_mat, c, _, l_r = linear_gaussian(rng)
    n = 2000
    x = m_x + rng.normal(size=(n, 2)) @ l_x.T
    y = x @ b_mat.T + c + rng.normal(size=(n, 3)) @ l_r.T
    model = fit_gmm(np.hstack([x, y]), n_components=1, reg_covar=0.0)
    cond = model.conditional([0, 1], [2, 3, 4])
    design = np.hstack([x, np.ones((n, 1))])
    coef = np.linalg.lstsq(design, y, rcond=None)[0]  # (3, 3): rows B^T then c
    np.testing.assert_allclose(cond.regression[0], coef[:2].T, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(cond.offsets[0], coef[2], rtol=1e-8, atol=1e-10)
    # and the statistics recover the true model within a few standard errors
    np.testing.assert_allclose(cond.regression[0], b_mat, atol=0.03)
    np.testing.assert_allclose(cond.offsets[0], c, atol=0.03)


def test_gmr_recovers_a_sine_from_noisy_samples() -> None:
    """y = sin x + N(0, 0.05^2) on [0, 2 pi]: within 0.06 everywhere inside, RMS below 0.03."""
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 2.0 * math.pi, 1500)
    y = np.sin(x) + rng.normal(0.0, 0.05, x.size)
    model = fit_gmm(np.column_stack([x, y]), n_components=8, seed=0)
    grid = np.linspace(0.3, 2.0 * math.pi - 0.3, 400)
    err = model.conditional([0], [1]).predict_batch(grid[:, None])[:, 0] - np.sin(grid)
    assert np.abs(err).max() < 0.06, np.abs(err).max()
    assert np.sqrt(np.mean(err**2)) < 0.03, np.sqrt(np.mean(err**2))


THREE_MEANS = np.array([[0.0, 0.0], [6.0, 1.0], [2.0, 7.0]])


def three_blobs(rng: np.random.Generator, n: int = 300) -> np.ndarray:
    covs = [np.diag([1.0, 0.5]), np.array([[0.8, 0.3], [0.3, 0.6]]), np.diag([0.4, 1.2])]
    return np.vstack(
        [rng.multivariate_normal(m, s, size=n) for m, s in zip(THREE_MEANS, covs, strict=True)]
    )


def test_bic_chooses_three_components_for_a_three_component_mixture() -> None:
    data = three_blobs(np.random.default_rng(4), n=200)
    model = fit_gmm(data, max_components=5)
    assert model.n_components == 3
    found = model.means[np.argsort(model.means[:, 0] + 10.0 * model.means[:, 1])]
    np.testing.assert_allclose(found, THREE_MEANS[[0, 1, 2]], atol=0.2)
    np.testing.assert_allclose(np.sort(model.weights), 1.0 / 3.0, atol=0.01)
    # and one for one Gaussian: the log n penalty does not let EM split a blob
    one = np.random.default_rng(5).multivariate_normal([1.0, 2.0], np.diag([1.0, 2.0]), 500)
    assert fit_gmm(one, max_components=3).n_components == 1
    assert "bic" in CRITERIA and "aic" in CRITERIA
    assert fit_gmm(data, max_components=4, criterion="aic").n_components >= 3


def test_seeded_fits_are_reproducible() -> None:
    data = three_blobs(np.random.default_rng(6), n=100)
    a = fit_gmm(data, max_components=3, seed=7)
    b = fit_gmm(data, max_components=3, seed=7)
    for name in ("weights", "means", "covariances"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_log_pdf_matches_scipy_and_integrates_to_one() -> None:
    rng = np.random.default_rng(7)
    model = random_model(rng, 3, 2)
    z = rng.normal(scale=3.0, size=(25, 2))
    ref = np.log(
        sum(
            w * multivariate_normal.pdf(z, m, s)
            for w, m, s in zip(model.weights, model.means, model.covariances, strict=True)
        )
    )
    np.testing.assert_allclose(model.log_pdf(z), ref, rtol=1e-12)
    assert np.shape(model.log_pdf(z[0])) == ()
    assert model.pdf(z[0]) == pytest.approx(math.exp(ref[0]), rel=1e-12)
    one_d = GaussianMixtureModel([0.3, 0.7], [[-1.0], [2.0]], [[[0.5]], [[1.5]]])
    grid = np.linspace(-12.0, 14.0, 20001)
    assert np.trapezoid(one_d.pdf(grid[:, None]), grid) == pytest.approx(1.0, abs=1e-9)


def test_a_zero_weight_component_is_never_responsible() -> None:
    model = GaussianMixtureModel(
        [1.0, 0.0], [[0.0, 0.0], [5.0, 5.0]], [np.eye(2), [[1.0, 0.9], [0.9, 1.0]]]
    )
    cond = model.conditional([0], [1])
    x = np.array([5.0])
    np.testing.assert_array_equal(cond.responsibilities(x), [1.0, 0.0])
    np.testing.assert_allclose(cond.predict(x), [0.0], atol=1e-15)
    np.testing.assert_allclose(cond.predict(x), gmr_direct(model, x, [0], [1]), atol=1e-15)


# --------------------------------------------------------------------------- round trip


def test_json_round_trip_gives_identical_predictions() -> None:
    rng = np.random.default_rng(8)
    model = random_model(rng, 5, 4)
    back = GaussianMixtureModel.from_dict(json.loads(json.dumps(model.to_dict())))
    for name in ("weights", "means", "covariances"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    x = near_queries(rng, model, [0, 3], 20)
    a, b = model.conditional([0, 3], [1, 2]), back.conditional([0, 3], [1, 2])
    np.testing.assert_array_equal(a.predict_batch(x), b.predict_batch(x))
    for row in x:
        np.testing.assert_array_equal(a.predict(row), b.predict(row))


def test_from_dict_names_missing_and_unknown_keys() -> None:
    good = random_model(np.random.default_rng(9), 2, 2).to_dict()
    with pytest.raises(ConfigError, match=r"missing \['means'\]"):
        GaussianMixtureModel.from_dict({k: v for k, v in good.items() if k != "means"})
    with pytest.raises(ConfigError, match=r"unknown \['extra'\]"):
        GaussianMixtureModel.from_dict({**good, "extra": 1})


def test_model_arrays_are_read_only() -> None:
    model = random_model(np.random.default_rng(10), 2, 3)
    with pytest.raises(ValueError, match="read-only"):
        model.means[0, 0] = 1.0
    cond = model.conditional([0], [1, 2])
    with pytest.raises(ValueError, match="read-only"):
        cond.regression[0, 0, 0] = 1.0


# --------------------------------------------------------------------------- errors


EYE2 = np.eye(2)


@pytest.mark.parametrize(
    ("weights", "means", "covariances", "match"),
    [
        ([1.2, -0.2], [[0, 0], [1, 1]], [EYE2, EYE2], "every weight >= 0"),
        ([0.5, 0.4], [[0, 0], [1, 1]], [EYE2, EYE2], "sum of 1"),
        ([1.0], [[0, 0]], [[[1.0, 2.0], [2.0, 1.0]]], r"covariances\[0\]: expected a positive def"),
        ([1.0], [[0, 0]], [[[1.0, 0.0], [0.0, 0.0]]], "positive definite"),
        ([1.0], [[0, 0]], [[[1.0, 0.1], [0.0, 1.0]]], "symmetric"),
        ([1.0], [[0, 0]], [EYE2, EYE2], r"expected shape \(1, 2, 2\)"),
        ([0.5, 0.5], [[0, 0]], [EYE2, EYE2], r"means: expected shape \(2, D\)"),
        ([1.0], [[0, np.nan]], [EYE2], "finite"),
        ([], np.zeros((0, 2)), np.zeros((0, 2, 2)), "at least one component"),
        ([[1.0]], [[0, 0]], [EYE2], "1-D array"),
    ],
)
def test_bad_models_raise_config_errors(weights, means, covariances, match) -> None:
    with pytest.raises(ConfigError, match=match):
        GaussianMixtureModel(weights, means, covariances)


@pytest.mark.parametrize(
    ("i_dims", "o_dims", "match"),
    [
        ([0, 1], [1, 2], r"overlap in dims \[1\]"),
        ([0], [3], r"expected dims in \[0, 3\)"),
        ([-1], [0], r"expected dims in \[0, 3\)"),
        ([], [0], "at least one dim"),
        ([0, 0], [1], "distinct"),
        ([True], [1], "sequence of ints"),
        ([0.5], [1], "sequence of ints"),
        (0, [1], "sequence of ints"),
    ],
)
def test_bad_dims_raise_config_errors(i_dims, o_dims, match) -> None:
    model = random_model(np.random.default_rng(11), 2, 3)
    with pytest.raises(ConfigError, match=match):
        model.conditional(i_dims, o_dims)
    with pytest.raises(ConfigError, match=match):
        gmr_direct(model, np.zeros(1), i_dims, o_dims)


def test_bad_queries_raise_input_errors() -> None:
    cond = random_model(np.random.default_rng(12), 3, 3).conditional([0, 2], [1])
    for method in (cond.predict, cond.responsibilities, cond.jacobian, cond.predict_covariance):
        with pytest.raises(InputError, match="finite"):
            method(np.array([0.0, np.nan]))
        with pytest.raises(InputError, match="finite"):
            method(np.array([np.inf, 0.0]))
        with pytest.raises(InputError, match=r"expected shape \(2,\) for input dims \[0, 2\]"):
            method(np.zeros(3))
        with pytest.raises(InputError, match=r"expected shape \(2,\)"):
            method(np.zeros((1, 2)))
        with pytest.raises(InputError, match="overflow"):
            method(np.array([1e200, 0.0]))
    with pytest.raises(InputError, match="row 3: expected finite"):
        cond.predict_batch(np.vstack([np.zeros((3, 2)), [[np.nan, 0.0]]]))
    with pytest.raises(InputError, match=r"expected shape \(n, 2\)"):
        cond.predict_batch(np.zeros(2))
    with pytest.raises(InputError, match="finite"):
        gmr_direct(random_model(np.random.default_rng(1), 2, 2), [np.nan], [0], [1])
    with pytest.raises(HandoverError):  # one type catches every error of the package
        cond.predict(np.zeros(5))


def test_a_query_just_inside_the_limit_is_finite() -> None:
    cond = random_model(np.random.default_rng(13), 4, 3).conditional([0], [1, 2])
    x = np.array([0.999 * cond.x_limit])
    assert np.all(np.isfinite(cond.predict(x)))
    assert np.all(np.isfinite(cond.responsibilities(x)))


@pytest.mark.parametrize(
    ("data", "kwargs", "error", "match"),
    [
        (np.array([[0.0, 1.0], [np.nan, 2.0], [1.0, 1.0]]), {}, InputError, r"rows \[1\]"),
        (np.array([[0.0, np.inf]] * 5), {}, InputError, "finite"),
        (np.zeros((2, 2)), {}, InputError, "at least 3 samples"),
        (np.zeros((5, 2)), {"n_components": 6}, InputError, "at least 6 samples"),
        (np.zeros(10), {}, InputError, r"shape \(n_samples, n_dims\)"),
        (np.zeros((10, 2)), {"criterion": "mdl"}, ConfigError, r"one of \['aic', 'bic'\]"),
        (np.zeros((10, 2)), {"n_components": 0}, ConfigError, "n_components"),
        (np.zeros((10, 2)), {"max_components": 0}, ConfigError, "max_components"),
        (np.zeros((10, 2)), {"reg_covar": -1.0}, ConfigError, "reg_covar"),
        (np.zeros((10, 2)), {"n_init": 0}, ConfigError, "n_init"),
    ],
)
def test_bad_fit_arguments_raise_clear_errors(data, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        fit_gmm(data, **kwargs)


def test_fit_without_scikit_learn_says_how_to_install_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "sklearn.mixture", None)  # import now raises ImportError
    with pytest.raises(NotAvailableError, match=r'pip install "handoverkit\[learning\]"'):
        fit_gmm(np.random.default_rng(0).normal(size=(20, 2)))


# --------------------------------------------------------------------------- speed


def test_the_precomputed_query_is_much_faster_than_the_direct_one() -> None:
    """A ratio, not a wall-clock bound (the suite runs on shared machines).

    K = 8, D = 7 (3 in, 4 out): measured about 15 us against 4 ms here
    (``benchmarks/bench_gmr.py``); asserting only a tenfold gain.
    """
    rng = np.random.default_rng(14)
    model = random_model(rng, 8, 7)
    cond: GMRConditional = model.conditional([0, 1, 2], [3, 4, 5, 6])
    x = near_queries(rng, model, [0, 1, 2], 1)[0]

    def best_of(fn, n: int) -> float:
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best = min(best, (time.perf_counter() - t0) / n)
        return best

    fast = best_of(lambda: cond.predict(x), 500)
    direct = best_of(lambda: gmr_direct(model, x, [0, 1, 2], [3, 4, 5, 6]), 20)
    assert direct > 10 * fast, f"{fast * 1e6:.1f} us against {direct * 1e6:.1f} us"
