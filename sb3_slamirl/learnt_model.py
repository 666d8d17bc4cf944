"""The ``learnt`` safety model, beyond the paper: the IRL reward's Q over what the logged data shows predicts loss.

The hand rules of the SLAM-safe planners each encode knowledge of one tracker at one frame rate: the change
of turn it survives, the overlap it needs. Here that knowledge is learnt. A
:class:`~sb3_slamirl.policies.CellQ` over :class:`~sb3_slamirl.envs.tabular.CellDiscretizer`'s cells (the
change of turn from the last step, a reversal, the ΔFOV the action is predicted to keep, the tracked
points; every bin edge a quantile of the logged data) is learnt offline from the same logged transitions,
with the IRL reward ``w · φ`` of the chosen iteration and the expert's failure model. The same model with
Algorithm 2's reward is the expert on that state (``learnt_expert.npz``), so that Fig. 3 compares the two on
equal terms. Beside the Q, the same transitions fit a :class:`~sb3_slamirl.policies.FailureModel`: the
probability that an action loses the tracker, by logistic regression over the unbinned features the cells are
cut from, which pools every transition where a cell has only its own few dozen, and the tracked points logged
after a step by the count it kept (:class:`~sb3_slamirl.policies.NextTracked`), at which the look-ahead prices
its later steps. The ``learnt`` planner gates by
the Q, its threshold chosen on the training transitions by Youden's J
(:func:`~sb3_slamirl.artifacts.threshold_from_transitions`), and adds to each action's path cost its predicted
loss probability in steps of the safest action's: a step costs the loss probability of the safest action,
averaged over the logged states, so a route is priced by the losses it is expected to suffer. No number of
it is set by hand.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from sb3_slamirl.artifacts import (
    LEARNT_EXPERT_MODEL,
    LEARNT_MODEL,
    expert_failure_model,
    resolve_dataset,
    threshold_from_transitions,
)
from sb3_slamirl.envs.tabular import CellDiscretizer, with_overlap
from sb3_slamirl.features import ABSORBING_FAILURE_FEATURES, expert_reward_from_features
from sb3_slamirl.io import read_json, write_json
from sb3_slamirl.irl import linear_reward
from sb3_slamirl.policies import CellQ, CellReport, FailureModel, NextTracked

_TRACKED_COUNT, _KEPT_COUNT = 0, 4  # columns of CellDiscretizer.action_features


def inputs(data: Any) -> tuple[np.ndarray, np.ndarray]:
    """The model's inputs before and after each logged step: the observation and each action's predicted ΔFOV.

    :param data: a :class:`~sb3_slamirl.data.TransitionDataset` (with ``predicted_overlap``).
    """
    return (
        with_overlap(data.observations, data.predicted_overlap),
        with_overlap(data.next_observations, data.next_predicted_overlap),
    )


def learn_cell_model(
    data: Any, weights: Any | None, gamma: float, failure: str, seed: int = 0
) -> tuple[CellQ, CellReport]:
    """A :class:`CellQ` learnt offline from ``data`` with reward ``w · φ`` (or Algorithm 2's, ``weights=None``).

    :param data: logged transitions with ``features`` and ``predicted_overlap``.
    :param weights: the IRL reward weights; None: Algorithm 2's reward (the expert on this state).
    :param gamma: discount factor.
    :param failure: ``"absorbing"`` or ``"terminal"``, the expert's failure model.
    :param seed: seed of the model and of the SGD fill.
    """
    if failure not in ("absorbing", "terminal"):
        raise ValueError(f"unknown failure model {failure!r}; valid choices: ['absorbing', 'terminal']")
    features = np.asarray(data.features, dtype=np.float64)
    if weights is None:
        rewards, absorbing = (
            expert_reward_from_features(features),
            expert_reward_from_features(ABSORBING_FAILURE_FEATURES),
        )
    else:
        rewards, absorbing = linear_reward(features, weights), linear_reward(ABSORBING_FAILURE_FEATURES, weights)
    model = CellQ(CellDiscretizer.from_data(data.observations, data.actions, data.predicted_overlap), gamma, seed=seed)
    before, after = inputs(data)
    report = model.learn_offline(
        before,
        data.actions,
        after,
        data.terminations,
        rewards,
        absorbing_reward=float(absorbing) if failure == "absorbing" else None,
    )
    return model, report


def learn_failure_model(data: Any, discretizer: CellDiscretizer) -> tuple[FailureModel, float]:
    """The :class:`FailureModel` of the logged transitions: whether each action taken lost the tracker, from
    the features its cell is cut from (``discretizer.action_features``), with the price of a step set from
    every action of each logged state (:meth:`FailureModel.with_step_risk`) and the next frame's tracked points
    after the steps that kept the tracker (:class:`NextTracked`), and its ROC AUC on them.

    :param data: logged transitions with ``predicted_overlap``.
    :param discretizer: the learnt model's discretiser.
    """
    from sklearn.metrics import roc_auc_score

    before, after = inputs(data)
    every_action = discretizer.action_features(before)
    taken = every_action[np.arange(len(before)), np.asarray(data.actions, dtype=np.int64)]
    failed = np.asarray(data.terminations, dtype=bool)
    model = FailureModel.fit(taken, failed).with_step_risk(every_action)
    tracked_after = discretizer.action_features(after[~failed])[:, 0, _TRACKED_COUNT]
    kept = np.round(taken[~failed, _KEPT_COUNT])  # a count: the share times the tracked points, in floats
    model.next_tracked = NextTracked.fit(kept, tracked_after)
    return model, float(roc_auc_score(failed, model.probabilities(taken)))


def write_learnt_models(
    irl_dir: str | os.PathLike, expert_dir: str | os.PathLike, data_dir: str | os.PathLike
) -> dict[str, Path]:
    """Learn the ``learnt`` model (IRL weights) and its expert (Algorithm 2) and save them beside the others.

    ``irl_dir/learnt_model.npz`` and ``expert_dir/learnt_expert.npz``, with ``learnt_model.json`` beside the
    first: the share of cells visited and filled by regression, the threshold and the discretiser's edges.

    :param irl_dir: ``slamirl irl``'s folder (its ``summary.json`` gives the weights).
    :param expert_dir: ``slamirl expert``'s folder (its ``mu_expert.json`` gives γ and the failure model).
    :param data_dir: ``slamirl collect``'s folder, the transitions all of them were learnt from.
    :return: the two models' paths, by name (``learnt``, ``learnt-expert``).
    """
    from sb3_slamirl.data.dataset import load_transitions

    summary = read_json(Path(irl_dir) / "summary.json", "IRL summary")
    expert = read_json(Path(expert_dir) / "mu_expert.json", "expert's mu_E")
    data = load_transitions(resolve_dataset(data_dir))
    failure, gamma = expert_failure_model(expert_dir, expert), float(expert["gamma"])
    learnt, report = learn_cell_model(data, summary["best_weights"], gamma, failure)
    learnt.failure, failure_auc = learn_failure_model(data, learnt.discretizer)
    expert_model, expert_report = learn_cell_model(data, None, gamma, failure)
    choice = threshold_from_transitions(learnt, data, learnt.discretizer)
    paths = {"learnt": learnt.save(Path(irl_dir) / LEARNT_MODEL), "learnt-expert": expert_model.save(
        Path(expert_dir) / LEARNT_EXPERT_MODEL)}  # fmt: skip
    write_json(
        Path(irl_dir) / "learnt_model.json",
        {
            "cells": learnt.discretizer.n_cells,
            "visited_share": report.visited_share,
            "filled_share": report.filled_share,
            "expert_filled_share": expert_report.filled_share,
            "transitions": report.n_transitions,
            "sweeps": report.n_sweeps,
            "threshold": choice.threshold,
            "youden_j": choice.youden_j,
            "failure_roc_auc": failure_auc,
            "failure_step_risk": learnt.failure.step_risk,
            "discretizer": learnt.discretizer.to_dict(),
        },
    )
    return paths
