"""Bayesian model reduction / comparison between potential trajectories.

Paper, Methods "Bayesian model comparison" and Appendix A, Algorithm 2. For Gaussian full
prior ``N(eta, Pi^-1)``, reduced priors ``N(eta_m, Pi_m^-1)`` and full posterior
``N(mu, P^-1)`` (all diagonal here), the reduced posterior is

    P_m  = P - Pi + Pi_m
    mu_m = P_m^-1 (P mu - Pi eta + Pi_m eta_m)

and the log evidence of model ``m`` relative to the full model increases by

    dL_m = (mu_m P_m mu_m - eta_m Pi_m eta_m - mu P mu + eta Pi eta) / 2
           [+ ln|Pi_m P / (P_m Pi)| / 2, zero when Pi_m = Pi]

summed over the independent dimensions. Hidden causes are then
``v = softmax(gain_prior ln(A s) + gain_evidence l)`` (paper eq. ``causes``).
"""

from __future__ import annotations

import numpy as np


def reduced_posterior(
    mu: np.ndarray,
    eta: np.ndarray,
    eta_m: np.ndarray,
    P: float | np.ndarray,
    Pi: float | np.ndarray,
    Pi_m: float | np.ndarray,
) -> tuple[np.ndarray | float, np.ndarray | float]:
    """Reduced posterior (paper eq. ``mu_m``): ``P_m = P - Pi + Pi_m``,
    ``mu_m = P_m^-1 (P mu - Pi eta + Pi_m eta_m)``. Elementwise (diagonal precisions; floats
    for floats)."""
    P_m = P - Pi + Pi_m
    return (P * mu - Pi * eta + Pi_m * eta_m) / P_m, P_m


def log_evidence(
    mu: np.ndarray,
    eta: np.ndarray,
    eta_m: np.ndarray,
    P: float | np.ndarray,
    Pi: float | np.ndarray,
    Pi_m: float | np.ndarray,
    include_logdet: bool = True,
) -> np.ndarray:
    """Log-evidence increment of every reduced model (Algorithm 2), elementwise.

    mu, eta: ``(batch, ...)``; eta_m: ``(batch, cause, ...)``. Precisions broadcast.
    Returns ``(batch, cause)``: the increment summed over all trailing dimensions.
    """
    mu = mu[:, None]
    eta = eta[:, None]
    P_m = P - Pi + Pi_m
    mu_m = (P * mu - Pi * eta + Pi_m * eta_m) / P_m
    dl = 0.5 * (mu_m * P_m * mu_m - eta_m * Pi_m * eta_m - mu * P * mu + eta * Pi * eta)
    if include_logdet:
        # the precisions carry no batch axis: take the log once, not once per trial
        dl = dl + 0.5 * np.log(Pi_m * P / (P_m * Pi))
    increment: np.ndarray = dl.reshape(dl.shape[0], dl.shape[1], -1).sum(axis=-1)
    return increment


def log_evidence_shifted_means(
    mu: np.ndarray,
    eta: np.ndarray,
    eta_m: np.ndarray,
    P: np.ndarray,
    Pi: np.ndarray,
) -> np.ndarray:
    """:func:`log_evidence` for reduced priors that only move the mean (``Pi_m = Pi``).

    Then ``P_m = P``, the log-determinant term vanishes, and with ``delta = eta_m - eta``
    the increment is ``Pi delta (2 (mu - eta) + (Pi / P - 1) delta) / 2``: the same quantity
    in a third of the operations (every unit's evidence is of this kind). Shapes as in
    :func:`log_evidence`; ``P > 0``.
    """
    gap = mu - eta
    delta = eta_m - eta[:, None]
    dl = 0.5 * Pi * delta * (2.0 * gap[:, None] + (Pi / P - 1.0) * delta)
    increment: np.ndarray = dl.reshape(dl.shape[0], dl.shape[1], -1).sum(axis=-1)
    return increment


def softmax(z: np.ndarray, axis: int = -1) -> np.ndarray:
    """Numerically safe softmax."""
    z = z - z.max(axis=axis, keepdims=True)
    e = np.exp(z)
    p: np.ndarray = e / e.sum(axis=axis, keepdims=True)
    return p


def hidden_causes(
    A: np.ndarray, s: np.ndarray, log_ev: np.ndarray, gain_prior: float, gain_evidence: float
) -> np.ndarray:
    """``v = softmax(gain_prior ln(A s) + gain_evidence l)`` (Algorithm 4, first loop).

    A: ``(cause, state)``; s: ``(batch, state)``; log_ev: ``(batch, cause)``.
    """
    prior = np.log(np.maximum((A[None] * s[:, None, :]).sum(axis=-1), 1e-16))
    return softmax(gain_prior * prior + gain_evidence * log_ev)
