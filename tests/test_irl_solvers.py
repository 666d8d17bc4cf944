import numpy as np
import pytest

from sb3_slamirl.irl import ExpertMatchedError, max_margin_step, projection_step, solve_weights


@pytest.fixture
def separable():
    rng = np.random.default_rng(0)
    mu_expert = np.array([0.5, 4.0, 0.5, 3.0, 0.1])
    mu_policies = rng.uniform(0.0, 1.0, (6, 5)) * np.array([3.0, 1.0, 3.0, 1.0, 1.0])
    return mu_expert, mu_policies


def test_hard_margin_qp_gives_unit_w_and_constraints_hold(separable):
    mu_expert, mu_policies = separable
    result = max_margin_step(mu_expert, mu_policies)
    w, margin = result[:2]
    assert result.method == "hard_margin" and not result.fallback and result.status == "optimal"
    assert np.linalg.norm(w) == pytest.approx(1.0)
    # the unit-norm w is the QP's solution scaled by 1/||w*||, so the QP's constraints hold after scaling back
    scale = 2.0 / (w @ mu_expert - (mu_policies @ w).max())
    assert scale * w @ mu_expert >= 1 - 1e-6
    assert np.all(scale * mu_policies @ w <= -1 + 1e-6)
    assert margin == pytest.approx(result.gaps.min()) and margin > 0
    np.testing.assert_allclose(result.gaps, (mu_expert - mu_policies) @ w)


def test_infeasible_qp_falls_back_to_max_t_with_a_warning():
    mu_policy = np.array([1.0, 2.0, 0.5, 1.0, 0.2])
    # same per-step behaviour, twice as long: no hyperplane through the origin separates them
    with pytest.warns(RuntimeWarning, match="infeasible"):
        result = max_margin_step(2 * mu_policy, [mu_policy])
    assert result.fallback and result.method == "max_t"
    assert np.linalg.norm(result.w) == pytest.approx(1.0)
    assert result.margin == pytest.approx(np.linalg.norm(mu_policy), rel=1e-5)


def test_expert_inside_the_hull_or_equal_to_a_policy_is_reported():
    mus = np.array([[0.0, 2.0], [2.0, 0.0], [2.0, 2.0]])
    with pytest.warns(RuntimeWarning), pytest.raises(ExpertMatchedError, match="convex hull"):
        max_margin_step([1.5, 1.5], mus)
    with pytest.raises(ExpertMatchedError, match="policy 1"):
        max_margin_step([2.0, 0.0], mus)
    with pytest.raises(ExpertMatchedError):
        projection_step([2.0, 0.0], mus[1:2])


@pytest.mark.parametrize(
    ("mu_expert", "mu_policies", "message"),
    [
        ([1.0, 2.0], [], "empty"),
        ([1.0, 2.0], [[1.0, 2.0, 3.0]], "shape"),
        ([[1.0, 2.0]], [[1.0, 2.0]], "shape"),
        ([1.0, np.nan], [[0.0, 1.0]], "NaN"),
        ([1.0, 2.0], [[0.0, 1.0], [np.inf, 0.0]], r"rows \[1\]"),
    ],
)
def test_bad_input_is_a_clear_error(mu_expert, mu_policies, message):
    for method in ("max_margin", "projection"):
        with pytest.raises(ValueError, match=message):
            solve_weights(method, mu_expert, mu_policies)


def test_unknown_method():
    with pytest.raises(ValueError, match="unknown IRL method"):
        solve_weights("nope", [1.0], [[0.0]])


def test_projection_margins_never_grow_and_mixture_reproduces_mu_bar():
    rng = np.random.default_rng(1)
    mu_expert = rng.uniform(0, 5, 5)
    mus = rng.uniform(0, 5, (30, 5))
    margins = [projection_step(mu_expert, mus[: n + 1]).margin for n in range(len(mus))]
    assert np.all(np.diff(margins) <= 1e-12)
    result = projection_step(mu_expert, mus)
    assert np.linalg.norm(result.w) == pytest.approx(1.0)
    assert result.margin == pytest.approx(result.w @ (mu_expert - result.mu_bar))
    assert result.mixture.min() >= 0 and result.mixture.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(result.mixture @ mus, result.mu_bar)


def test_max_margin_margins_never_grow_while_separable(separable):
    mu_expert, mu_policies = separable
    margins = [max_margin_step(mu_expert, mu_policies[: n + 1]).margin for n in range(len(mu_policies))]
    assert np.all(np.diff(margins) <= 1e-6)
