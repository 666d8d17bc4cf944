"""The weight step of Algorithm 1: max-margin (the paper's QP, in cvxpy) and Abbeel and Ng's projection.

Both take μ_E and the ordered list of the policies' μ_j found so far and return unit-norm weights
``w`` with a ``margin``, and both raise :class:`ExpertMatchedError` when the found policies already
match the expert, so that no weights can separate them: that is convergence, not a failure.

Margins are comparable between the two: for max-margin, ``margin = min_j w · (μ_E - μ_j)`` with the
unit-norm ``w``; for projection, ``margin = ||μ_E - μ̄||`` (Abbeel and Ng's ``t``), which equals
``w · (μ_E - μ̄)``.
"""

from __future__ import annotations

import time
import warnings
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    import cvxpy as cp

METHODS = ("max_margin", "projection")
"""Names accepted wherever a weight step is chosen (:func:`solve_weights`, the loop, the callback)."""


class ExpertMatchedError(ValueError):
    """The found policies match μ_E (it equals one μ_j or lies in their convex hull): nothing to separate."""


class MarginStep(NamedTuple):
    """Result of :func:`max_margin_step`.

    :param w: unit-norm weights, shape (k,).
    :param margin: ``min_j w · (μ_E - μ_j)``.
    :param gaps: ``w · (μ_E - μ_j)`` for every policy, in order; ``gaps[-1]`` is the paper's stop test.
    :param method: ``"hard_margin"`` (the paper's QP) or ``"max_t"`` (the fallback).
    :param status: the cvxpy status of the problem that gave ``w``.
    :param fallback: True when the paper's QP was infeasible and ``"max_t"`` was used.
    :param solve_time: seconds spent in cvxpy.
    """

    w: np.ndarray
    margin: float
    gaps: np.ndarray
    method: str
    status: str
    fallback: bool
    solve_time: float


class ProjectionStep(NamedTuple):
    """Result of :func:`projection_step`.

    :param w: unit-norm weights ``(μ_E - μ̄) / ||μ_E - μ̄||``, shape (k,).
    :param margin: ``t = ||μ_E - μ̄||``; it never grows as policies are added.
    :param gaps: ``w · (μ_E - μ_j)`` for every policy, in order.
    :param mu_bar: the projection point μ̄, a convex combination of the μ_j.
    :param mixture: the combination's coefficients λ (λ ≥ 0, Σλ = 1), shape (n,): Abbeel and Ng's
        mixture policy picks policy j with probability λ_j per episode.
    """

    w: np.ndarray
    margin: float
    gaps: np.ndarray
    mu_bar: np.ndarray
    mixture: np.ndarray


def _check_inputs(mu_expert: Any, mu_policies: Any) -> tuple[np.ndarray, np.ndarray]:
    mu_e = np.array(mu_expert, dtype=np.float64)
    if mu_e.ndim != 1 or mu_e.size == 0:
        raise ValueError(f"mu_expert must be a non-empty vector of shape (k,), got shape {mu_e.shape}")
    mus = np.array(mu_policies, dtype=np.float64)
    if mus.size == 0:
        raise ValueError("mu_policies is empty: Algorithm 1 needs at least one policy (start from a random one)")
    if mus.ndim == 1:
        mus = mus[None, :]
    if mus.ndim != 2 or mus.shape[1] != mu_e.size:
        raise ValueError(f"mu_policies must have shape (n, {mu_e.size}) to match mu_expert, got {mus.shape}")
    if not np.all(np.isfinite(mu_e)):
        raise ValueError(f"mu_expert contains NaN or inf: {mu_e.tolist()}")
    bad = np.flatnonzero(~np.all(np.isfinite(mus), axis=1))
    if bad.size:
        raise ValueError(f"mu_policies rows {bad.tolist()} contain NaN or inf")
    return mu_e, mus


def _tolerance(mu_e: np.ndarray, mus: np.ndarray) -> float:
    # Distances below this are numerically zero at the scale of the feature expectations.
    return 1e-7 * max(1.0, float(np.abs(mu_e).max()), float(np.abs(mus).max()))


def _check_not_matched(mu_e: np.ndarray, mus: np.ndarray) -> None:
    distances = np.linalg.norm(mus - mu_e, axis=1)
    j = int(np.argmin(distances))
    if distances[j] <= _tolerance(mu_e, mus):
        raise ExpertMatchedError(
            f"mu_expert equals the feature expectations of policy {j} (distance {distances[j]:.3g}): "
            "that policy already matches the expert, so no weights separate them"
        )


def _solve(problem: cp.Problem, solver: str) -> float:
    import cvxpy as cp

    start = time.perf_counter()
    try:
        problem.solve(solver=solver)
    except cp.error.SolverError as err:
        raise RuntimeError(f"cvxpy solver {solver} failed on the IRL weight problem: {err}") from err
    return time.perf_counter() - start


def max_margin_step(mu_expert: Any, mu_policies: Any, solver: str = "CLARABEL") -> MarginStep:
    """Solve Algorithm 1's QP ``min ||w||²  s.t.  w·μ_E ≥ 1,  w·μ_j ≤ -1`` and normalise ``w``.

    The QP is infeasible whenever no hyperplane through the origin separates μ_E from the μ_j,
    which is common here because all μ are non-negative (e.g. μ_E = c·μ_j when the expert has the
    same per-step behaviour but survives longer). Then, with a warning, it falls back to Abbeel and
    Ng's max-margin form ``max t  s.t.  w·μ_E ≥ w·μ_j + t,  ||w||₂ ≤ 1``, which is always feasible
    and separates by an affine rather than a linear hyperplane; the result says ``method="max_t"``
    and ``fallback=True``. If its optimum is ``t ≤ 0``, μ_E lies in the convex hull of the μ_j: a
    mixture of found policies matches the expert and :class:`ExpertMatchedError` is raised.

    :param mu_expert: μ_E, shape (k,).
    :param mu_policies: μ_j of the policies found so far, shape (n, k) with n ≥ 1.
    :param solver: a cvxpy solver that handles second-order cones (CLARABEL, SCS, ...).
    :return: a :class:`MarginStep`; ``w`` and ``margin`` are its first two items.
    :raises ValueError: for wrong shapes, NaN/inf, or an empty policy set.
    :raises ExpertMatchedError: when μ_E equals some μ_j or lies in their convex hull.
    :raises RuntimeError: when the solver fails or returns a status other than optimal/infeasible.
    """
    import cvxpy as cp  # slow to import; only this step needs it

    mu_e, mus = _check_inputs(mu_expert, mu_policies)
    _check_not_matched(mu_e, mus)
    k = mu_e.size

    w = cp.Variable(k)
    hard = cp.Problem(cp.Minimize(cp.sum_squares(w)), [mu_e @ w >= 1, mus @ w <= -1])
    elapsed = _solve(hard, solver)
    if hard.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        if hard.status == cp.OPTIMAL_INACCURATE:
            warnings.warn("the max-margin QP was solved only inaccurately", RuntimeWarning, stacklevel=2)
        return _margin_result(w.value, mu_e, mus, "hard_margin", hard.status, False, elapsed)
    if hard.status not in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise RuntimeError(f"the max-margin QP ended with status {hard.status!r}")

    warnings.warn(
        "the max-margin QP is infeasible (no hyperplane through the origin separates mu_E from the policies); "
        "falling back to Abbeel and Ng's 'max t' form",
        RuntimeWarning,
        stacklevel=2,
    )
    w = cp.Variable(k)
    t = cp.Variable()
    max_t = cp.Problem(cp.Maximize(t), [(mu_e - mus) @ w >= t, cp.norm(w, 2) <= 1])
    elapsed += _solve(max_t, solver)
    if max_t.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise RuntimeError(f"the 'max t' fallback ended with status {max_t.status!r}")
    if t.value <= _tolerance(mu_e, mus):
        raise ExpertMatchedError(
            f"mu_expert lies in the convex hull of the policies' feature expectations (max t = {float(t.value):.3g}): "
            "a mixture of the found policies matches the expert, so no weights separate them"
        )
    return _margin_result(w.value, mu_e, mus, "max_t", max_t.status, True, elapsed)


def _margin_result(
    w: np.ndarray, mu_e: np.ndarray, mus: np.ndarray, method: str, status: str, fallback: bool, elapsed: float
) -> MarginStep:
    w = np.asarray(w, dtype=np.float64)
    w = w / np.linalg.norm(w)
    gaps = (mu_e - mus) @ w
    return MarginStep(w, float(gaps.min()), gaps, method, status, fallback, elapsed)


def projection_step(mu_expert: Any, mu_policies: Any) -> ProjectionStep:
    """Abbeel and Ng's projection step, with no QP solver.

    Starting from μ̄ = μ_1, each further μ_j moves μ̄ to the point of the segment [μ̄, μ_j]
    closest to μ_E. The coefficient is clipped to [0, 1], so μ̄ stays a mixture of the found
    policies and ``t = ||μ_E - μ̄||`` can only shrink as policies are added. It is recomputed from
    the whole ordered list, so the step is a pure function of its inputs, like
    :func:`max_margin_step`. A μ_j equal to the current μ̄ leaves it unchanged.

    :param mu_expert: μ_E, shape (k,).
    :param mu_policies: μ_j in the order they were found, shape (n, k) with n ≥ 1.
    :return: a :class:`ProjectionStep`; ``w`` and ``margin`` are its first two items.
    :raises ValueError: for wrong shapes, NaN/inf, or an empty policy set.
    :raises ExpertMatchedError: when μ̄ reaches μ_E, so that ``w`` is undefined.
    """
    mu_e, mus = _check_inputs(mu_expert, mu_policies)
    mu_bar = mus[0].copy()
    mixture = np.zeros(len(mus))
    mixture[0] = 1.0
    for j in range(1, len(mus)):
        step = mus[j] - mu_bar
        squared = float(step @ step)
        if squared == 0.0:
            continue
        alpha = float(np.clip(step @ (mu_e - mu_bar) / squared, 0.0, 1.0))
        mu_bar = mu_bar + alpha * step
        mixture *= 1.0 - alpha
        mixture[j] += alpha
    t = float(np.linalg.norm(mu_e - mu_bar))
    if t <= _tolerance(mu_e, mus):
        raise ExpertMatchedError(
            f"the projection point reached mu_expert (t = {t:.3g}): a mixture of the found policies matches the expert"
        )
    w = (mu_e - mu_bar) / t
    return ProjectionStep(w, t, (mu_e - mus) @ w, mu_bar, mixture)


def solve_weights(method: str, mu_expert: Any, mu_policies: Any) -> MarginStep | ProjectionStep:
    """Dispatch to :func:`max_margin_step` or :func:`projection_step` by name.

    :param method: one of :data:`METHODS`.
    :param mu_expert: μ_E, shape (k,).
    :param mu_policies: μ_j found so far, shape (n, k).
    """
    if method == "max_margin":
        return max_margin_step(mu_expert, mu_policies)
    if method == "projection":
        return projection_step(mu_expert, mu_policies)
    raise ValueError(f"unknown IRL method {method!r}; choose from {METHODS}")
