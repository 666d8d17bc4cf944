import warnings

import numpy as np
import pytest
import torch

from sb3_slamirl.envs.gridworld import FeatureGridWorld
from sb3_slamirl.irl import (
    IRLConfig,
    MaxMarginIRL,
    OfflineDQNLearner,
    OfflineTabularLearner,
    OnlineLearner,
    collect_random_transitions,
    feature_expectations,
)
from sb3_slamirl.policies import TabularQ

GAMMA = 0.9
FAST = {"gamma": GAMMA, "n_episodes": 10, "n_eval_episodes": 10}


@pytest.fixture(scope="module")
def setting():
    """Random logged transitions, and an expert learnt offline for the gridworld's true reward."""
    env = FeatureGridWorld()
    learner = OfflineTabularLearner(env, collect_random_transitions(FeatureGridWorld(), 3000, seed=0), gamma=GAMMA)
    expert = learner.learn(FeatureGridWorld.TRUE_WEIGHTS, seed=0)
    mu_expert = feature_expectations(env, expert, n_episodes=20, gamma=GAMMA, seed=5)
    return env, learner, mu_expert


@pytest.mark.parametrize("method", ["max_margin", "projection"])
def test_loop_matches_the_expert_on_the_gridworld(setting, method):
    env, learner, mu_expert = setting
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the max-t fallback may warn
        result = MaxMarginIRL(learner, env, mu_expert, IRLConfig(**FAST, method=method)).run()
    assert result.stop_reason in ("margin", "weights_converged", "expert_matched")
    assert result.history[0].weights is None and result.history[0].model_path is None
    assert [record.iteration for record in result.history] == list(range(len(result.history)))
    # the chosen policy's μ is within ε = 10 % of ||μ_E|| of the expert's, on held-out and training seeds
    assert result.best.evaluation["mu_distance"] <= 0.1 * np.linalg.norm(mu_expert.mu)
    assert np.linalg.norm(np.asarray(result.best.mu) - mu_expert.mu) <= 0.1 * np.linalg.norm(mu_expert.mu)
    # and its policy reaches the goal like the expert does
    assert result.best.evaluation["failure_rate"] == 1.0
    assert result.best.evaluation["mean_length"] <= 1.2 * mu_expert.lengths.mean()
    assert result.best_model is not None


def test_final_weights_rank_the_expert_above_every_found_policy(setting):
    env, learner, mu_expert = setting
    result = MaxMarginIRL(learner, env, mu_expert, IRLConfig(**FAST)).run()
    w = np.asarray(result.final_weights)
    assert np.linalg.norm(w) == pytest.approx(1.0)
    values = np.array([record.mu for record in result.history]) @ w
    assert np.all(w @ mu_expert.mu > values)
    # the goal feature gets the largest weight, as in the true reward
    assert np.argmax(w) == FeatureGridWorld.feature_names.index("goal")


def test_resume_after_an_interruption_gives_the_same_history(setting, tmp_path):
    env, learner, mu_expert = setting
    config = IRLConfig(**FAST, method="projection", max_iterations=3, epsilon=1e-6)
    uninterrupted = MaxMarginIRL(learner, env, mu_expert, config, run_dir=tmp_path / "a").run()

    def interrupt(record):
        if record.iteration == 2:
            raise KeyboardInterrupt

    irl = MaxMarginIRL(learner, env, mu_expert, config, run_dir=tmp_path / "b", on_iteration=interrupt)
    with pytest.raises(KeyboardInterrupt):
        irl.run()
    with pytest.raises(FileExistsError, match="resume"):
        MaxMarginIRL(learner, env, mu_expert, config, run_dir=tmp_path / "b").run()
    resumed = MaxMarginIRL(learner, env, mu_expert, config, run_dir=tmp_path / "b").run(resume=True)
    assert resumed.history == uninterrupted.history
    assert resumed.stop_reason == uninterrupted.stop_reason == "max_iterations"
    assert (tmp_path / "b" / resumed.best.model_path).is_file()
    # a finished run resumes to the same result without learning anything
    again = MaxMarginIRL(learner, env, mu_expert, config, run_dir=tmp_path / "b").run(resume=True)
    assert again.history == uninterrupted.history and again.best == uninterrupted.best


def test_resume_checks_the_settings(setting, tmp_path):
    env, learner, mu_expert = setting
    # resuming where there is nothing to resume starts afresh
    MaxMarginIRL(learner, env, mu_expert, IRLConfig(**FAST, max_iterations=1), run_dir=tmp_path).run(resume=True)
    assert (tmp_path / "checkpoint.json").is_file()
    with pytest.raises(ValueError, match="other settings"):
        MaxMarginIRL(learner, env, mu_expert, IRLConfig(**FAST, max_iterations=2), run_dir=tmp_path).run(resume=True)


def test_bad_config():
    with pytest.raises(ValueError, match="method"):
        IRLConfig(method="nope")
    with pytest.raises(ValueError, match="criterion"):
        IRLConfig(select_by="nope")


@pytest.fixture
def one_torch_thread():
    # the test machine's cores are shared: torch's thread pool makes tiny networks several times slower
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_loop_runs_with_the_dqn_and_online_learners(setting, one_torch_thread):
    env, learner, mu_expert = setting
    config = IRLConfig(gamma=GAMMA, n_episodes=3, n_eval_episodes=2, max_iterations=1)
    learners = [
        OfflineDQNLearner(env, learner.dataset, gamma=GAMMA, gradient_steps=50),
        OnlineLearner(
            FeatureGridWorld,
            lambda train_env, seed: TabularQ("TabularPolicy", train_env, gamma=GAMMA, learning_rate=0.5, seed=seed),
            total_timesteps=1000,
        ),
    ]
    for other in learners:
        result = MaxMarginIRL(other, env, mu_expert, config).run()
        assert result.n_iterations == 1  # a weak learner may leave w unchanged: any stop reason is fine
        assert result.best_model is not None and hasattr(result.best_model, "predict")
