"""Fidelity 2: accumulated log evidence vs the closed-form Gaussian model reduction."""

from __future__ import annotations

import numpy as np

from aif_agent import bmr


def _log_normal(x, mean, prec):
    return 0.5 * np.log(prec / (2 * np.pi)) - 0.5 * prec * (x - mean) ** 2


def _quadrature_log_evidence(mu, eta, eta_m, P, Pi, Pi_m):
    """ln E_q[p(theta|m) / p(theta)] by numerical integration (independent of bmr.py)."""
    grid = np.linspace(mu - 12 / np.sqrt(P), mu + 12 / np.sqrt(P), 200001)
    log_integrand = (_log_normal(grid, mu, P) + _log_normal(grid, eta_m, Pi_m)
                     - _log_normal(grid, eta, Pi))
    peak = log_integrand.max()
    return peak + np.log(np.trapezoid(np.exp(log_integrand - peak), grid))


def test_log_evidence_matches_closed_form_integral_on_random_inputs():
    rng = np.random.default_rng(0)
    for _ in range(20):
        mu, eta, eta_m = rng.normal(size=3)
        Pi, Pi_m = rng.uniform(0.5, 3.0, size=2)
        P = Pi + rng.uniform(0.5, 3.0)  # posterior more precise than the prior
        got = bmr.log_evidence(np.array([mu]), np.array([eta]), np.array([[eta_m]]),
                               P, Pi, Pi_m)[0, 0]
        np.testing.assert_allclose(got, _quadrature_log_evidence(mu, eta, eta_m, P, Pi, Pi_m),
                                   rtol=1e-6, atol=1e-8)


def test_reduced_posterior_mean_matches_integral():
    rng = np.random.default_rng(1)
    mu, eta, eta_m = rng.normal(size=3)
    P, Pi, Pi_m = 3.0, 1.2, 0.7
    mu_m, P_m = bmr.reduced_posterior(mu, eta, eta_m, P, Pi, Pi_m)
    grid = np.linspace(-20, 20, 400001)
    log_q_m = (_log_normal(grid, mu, P) + _log_normal(grid, eta_m, Pi_m)
               - _log_normal(grid, eta, Pi))
    w = np.exp(log_q_m - log_q_m.max())
    w /= np.trapezoid(w, grid)
    mean = np.trapezoid(grid * w, grid)
    var = np.trapezoid((grid - mean) ** 2 * w, grid)
    np.testing.assert_allclose(mu_m, mean, rtol=1e-6)
    np.testing.assert_allclose(1 / P_m, var, rtol=1e-5)


def test_log_evidence_sums_independent_dimensions_and_models():
    rng = np.random.default_rng(2)
    mu, eta = rng.normal(size=(2, 3, 4)), rng.normal(size=(2, 3, 4))
    eta_m = rng.normal(size=(2, 5, 3, 4))
    got = bmr.log_evidence(mu, eta, eta_m, 2.0, 1.0, 1.0)
    assert got.shape == (2, 5)
    for b in range(2):
        for m in range(5):
            ref = sum(_quadrature_log_evidence(mu[b, i, j], eta[b, i, j], eta_m[b, m, i, j],
                                               2.0, 1.0, 1.0)
                      for i in range(3) for j in range(4))
            np.testing.assert_allclose(got[b, m], ref, rtol=1e-6)


def test_algorithm2_without_logdet_equals_full_formula_when_prior_precisions_match():
    rng = np.random.default_rng(3)
    mu, eta, eta_m = rng.normal(size=(1, 6)), rng.normal(size=(1, 6)), rng.normal(size=(1, 2, 6))
    a = bmr.log_evidence(mu, eta, eta_m, 2.0, 1.0, 1.0, include_logdet=False)
    b = bmr.log_evidence(mu, eta, eta_m, 2.0, 1.0, 1.0, include_logdet=True)
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_hidden_causes_favour_the_model_with_more_evidence():
    A = np.eye(3)
    s = np.full((1, 3), 1 / 3)
    v = bmr.hidden_causes(A, s, np.array([[0.0, 1.0, -1.0]]), 0.5, 15.0)
    assert np.argmax(v[0]) == 1 and np.isclose(v.sum(), 1.0)
