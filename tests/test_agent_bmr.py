"""Fidelity 2: accumulated log evidence vs the closed-form Gaussian model reduction."""

from __future__ import annotations

import numpy as np

from aif_agent import bmr


def _log_normal(x, mean, prec):
    return 0.5 * np.log(prec / (2 * np.pi)) - 0.5 * prec * (x - mean) ** 2


def _quadrature_log_evidence(mu, eta, eta_m, P, Pi, Pi_m):
    """ln E_q[p(theta|m) / p(theta)] by numerical integration (independent of bmr.py)."""
    if Pi == 0 and Pi_m == 0:
        return 0.0  # flat priors: the reduced model is the full one
    grid = np.linspace(mu - 12 / np.sqrt(P), mu + 12 / np.sqrt(P), 200001)
    log_integrand = _log_normal(grid, mu, P) + _log_normal(grid, eta_m, Pi_m) - _log_normal(grid, eta, Pi)
    peak = log_integrand.max()
    return peak + np.log(np.trapezoid(np.exp(log_integrand - peak), grid))


def test_log_evidence_matches_closed_form_integral_on_random_inputs():
    rng = np.random.default_rng(0)
    for _ in range(20):
        mu, eta, eta_m = rng.normal(size=3)
        Pi, Pi_m = rng.uniform(0.5, 3.0, size=2)
        P = Pi + rng.uniform(0.5, 3.0)  # posterior more precise than the prior
        got = bmr.log_evidence(np.array([mu]), np.array([eta]), np.array([[eta_m]]), P, Pi, Pi_m)[0, 0]
        np.testing.assert_allclose(
            got, _quadrature_log_evidence(mu, eta, eta_m, P, Pi, Pi_m), rtol=1e-6, atol=1e-8
        )


def test_reduced_posterior_mean_matches_integral():
    rng = np.random.default_rng(1)
    mu, eta, eta_m = rng.normal(size=3)
    P, Pi, Pi_m = 3.0, 1.2, 0.7
    mu_m, P_m = bmr.reduced_posterior(mu, eta, eta_m, P, Pi, Pi_m)
    grid = np.linspace(-20, 20, 400001)
    log_q_m = _log_normal(grid, mu, P) + _log_normal(grid, eta_m, Pi_m) - _log_normal(grid, eta, Pi)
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
            ref = sum(
                _quadrature_log_evidence(mu[b, i, j], eta[b, i, j], eta_m[b, m, i, j], 2.0, 1.0, 1.0)
                for i in range(3)
                for j in range(4)
            )
            np.testing.assert_allclose(got[b, m], ref, rtol=1e-6)


def test_algorithm2_without_logdet_equals_full_formula_when_prior_precisions_match():
    rng = np.random.default_rng(3)
    mu, eta, eta_m = rng.normal(size=(1, 6)), rng.normal(size=(1, 6)), rng.normal(size=(1, 2, 6))
    a = bmr.log_evidence(mu, eta, eta_m, 2.0, 1.0, 1.0, include_logdet=False)
    b = bmr.log_evidence(mu, eta, eta_m, 2.0, 1.0, 1.0, include_logdet=True)
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_the_shifted_means_form_is_algorithm2_with_equal_precisions_per_unit():
    """The agent's evidence (reduced priors that only move the mean) against the general
    formula, with per-unit precisions that broadcast like the agent's, a zero-precision unit
    included (it must add exactly nothing)."""
    rng = np.random.default_rng(4)
    mu, eta = rng.normal(size=(7, 4, 3, 1)), rng.normal(size=(7, 4, 3, 1))
    eta_m = rng.normal(size=(7, 3, 4, 3, 1))
    Pi = rng.uniform(0.1, 2.0, size=(4, 3, 1))
    Pi[1, 2] = 0.0
    P = np.maximum(1.7 * Pi, 1e-12)
    got = bmr.log_evidence_shifted_means(mu, eta, eta_m, P, Pi)
    ref = bmr.log_evidence(mu, eta, eta_m, P, Pi, Pi, include_logdet=False)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)
    only = np.zeros((4, 3, 1))
    only[1, 2] = 1.0  # keep the zero-precision unit's (nonzero) errors alone
    zero = bmr.log_evidence_shifted_means(mu * only, eta * only, eta_m * only, P, Pi)
    assert np.all(zero == 0.0)


def test_hidden_causes_favour_the_model_with_more_evidence():
    A = np.eye(3)
    s = np.full((1, 3), 1 / 3)
    v = bmr.hidden_causes(A, s, np.array([[0.0, 1.0, -1.0]]), 0.5, 15.0)
    assert np.argmax(v[0]) == 1 and np.isclose(v.sum(), 1.0)


def test_agent_accumulates_evidence_in_every_unit_with_causes_using_the_dynamics_precisions():
    """The agent's accumulated l_m (Algorithm 2 summed over steps) equals the sum, over the
    level-4/5 extrinsic units and the intrinsic units of levels 1-5, of the closed-form
    increments computed independently by quadrature, each unit with the dynamics precision
    its update uses (prior = reduced precision; a unit of precision 0 adds nothing)."""
    from aif_agent import AgentConfig
    from aif_agent.agent import accumulate_evidence
    from aif_agent.dynamics import Dynamics
    from aif_agent.state import AgentState, make_params

    rng = np.random.default_rng(4)
    cfg = AgentConfig()
    params = make_params(cfg)
    state = AgentState(
        mu_int=np.zeros((1, 5, 3, 2)),
        mu_int1=np.zeros((1, 5, 3, 2)),
        mu_ext=np.zeros((1, 5, 3, 3)),
        mu_ext1=np.zeros((1, 5, 3, 3)),
        log_ev4=np.zeros((1, 3)),
        log_ev5=np.zeros((1, 2)),
        v4=np.zeros((1, 3)),
        v5=np.zeros((1, 2)),
        s=np.zeros((1, 6)),
        D=np.zeros((1, 6)),
        G=np.zeros((1, 27)),
        q_pi=np.zeros((1, 27)),
    )
    r = cfg.pi_bmr_post  # posterior precision of each unit = r * its dynamics precision
    pi_e = {
        (3, 0): cfg.pi_x_ext,
        (3, 1): cfg.pi_x_ext_tool,
        (3, 2): cfg.pi_x_target,
        (4, 1): cfg.pi_x_ext_tool,
        (4, 2): cfg.pi_x_target,
    }
    pi_i = {(lv, e): (cfg.pi_x_int if e == 0 else cfg.pi_x_pot) for lv in range(4) for e in range(3)}
    pi_i.update({(4, 1): cfg.pi_x_pot, (4, 2): cfg.pi_x_grip})
    assert len(set(pi_e.values()) | set(pi_i.values())) > 2  # the precisions differ
    expect4, expect5 = np.zeros(3), np.zeros(2)
    for _ in range(3):
        state = state._replace(
            mu_ext1=rng.normal(size=(1, 5, 3, 3)) * 0.1, mu_int1=rng.normal(size=(1, 5, 3, 2)) * 0.1
        )
        dyn = Dynamics(
            eta_ext1=rng.normal(size=(1, 5, 3, 3)) * 0.1,
            f4_ext=rng.normal(size=(1, 3, 1, 3, 3)) * 0.1,
            f5_ext=rng.normal(size=(1, 2, 1, 3, 3)) * 0.1,
            eta_int1=rng.normal(size=(1, 5, 3, 2)) * 0.1,
            f4_int=rng.normal(size=(1, 3, 4, 3, 1)) * 0.1,
            f5_int=rng.normal(size=(1, 2, 1, 3, 2)) * 0.1,
        )
        state = accumulate_evidence(state, params, dyn)
        for m in range(3):
            expect4[m] += cfg.step_time * (
                sum(
                    _quadrature_log_evidence(
                        state.mu_ext1[0, 3, e, d],
                        dyn.eta_ext1[0, 3, e, d],
                        dyn.f4_ext[0, m, 0, e, d],
                        r * pi_e[3, e],
                        pi_e[3, e],
                        pi_e[3, e],
                    )
                    for e in range(3)
                    for d in range(3)
                )
                + sum(
                    _quadrature_log_evidence(
                        state.mu_int1[0, lv, e, 0],
                        dyn.eta_int1[0, lv, e, 0],
                        dyn.f4_int[0, m, lv, e, 0],
                        r * pi_i[lv, e],
                        pi_i[lv, e],
                        pi_i[lv, e],
                    )
                    for lv in range(4)
                    for e in range(3)
                )
            )
        for m in range(2):
            expect5[m] += cfg.step_time * (
                sum(
                    _quadrature_log_evidence(
                        state.mu_ext1[0, 4, e, d],
                        dyn.eta_ext1[0, 4, e, d],
                        dyn.f5_ext[0, m, 0, e, d],
                        r * pi_e[4, e],
                        pi_e[4, e],
                        pi_e[4, e],
                    )
                    for e in (1, 2)
                    for d in range(3)
                )
                + sum(
                    _quadrature_log_evidence(
                        state.mu_int1[0, 4, e, d],
                        dyn.eta_int1[0, 4, e, d],
                        dyn.f5_int[0, m, 0, e, d],
                        r * pi_i[4, e],
                        pi_i[4, e],
                        pi_i[4, e],
                    )
                    for e in (1, 2)
                    for d in range(2)
                )
            )
    np.testing.assert_allclose(state.log_ev4[0], expect4, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(state.log_ev5[0], expect5, rtol=1e-6, atol=1e-9)
