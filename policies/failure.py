"""A failure model: the probability that an action loses the tracker, fitted to logged transitions.

A :class:`~sb3_slamirl.policies.CellQ` learns one value per cell from the transitions that fall in it; with a
few thousand transitions that is a few dozen per cell, too few to tell a step that loses the tracker once in a
hundred from one that loses it once in twenty. A logistic regression over the pairs' unbinned features pools
every transition: its inputs are what the cells are cut from (the discretiser's ``action_features``: tracked
points, reversal, change of turn, share of inliers kept) and the count kept, the counts on a log scale,
expanded to all their products up to degree 3 and standardised. Fitting is scikit-learn's; the model keeps only arrays
(the scaler's and the regression's), so it saves beside a ``CellQ`` without pickle.

Like the other learners it knows nothing of SLAM: the features and the labels come from its caller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

DEGREE = 3
"""Degree of the features' products: out of sample (5 folds of whole episodes, the full profile's 4,000
transitions) degree 3 separated failing steps best (ROC AUC 0.875, against 0.863 for degree 2)."""

COUNT_COLUMNS = (0, 4)
"""Columns of the features that are counts (tracked points, inliers kept), taken on a log scale."""

NEXT_TRACKED_BINS = 20
"""Bins of the count of inliers a step keeps, each holding an equal share of the logged steps that kept the tracker."""

NEXT_TRACKED_LEVELS = (0.1, 0.3, 0.5, 0.7, 0.9)
"""Quantile levels of the next frame's tracked points drawn in each bin: the middles of five equal shares."""


@dataclass
class NextTracked:
    """The next frame's tracked points given the count of inliers a step is predicted to keep, as logged.

    A step that keeps 20 of the tracker's inliers is usually followed by a frame tracking 80 (new features
    are found), but in one of four by fewer than 30, and from there every step is likely to lose the tracker.
    A look-ahead that takes the tracked points to persist misses that; one that draws them from this
    distribution prices it. Each bin of the count kept holds the quantiles :data:`NEXT_TRACKED_LEVELS` of the
    next frame's tracked points: equally likely draws.

    :param edges: increasing counts kept that cut the bins (a count equal to an edge falls above it).
    :param quantiles: ``(len(edges) + 1, K)`` the next frame's tracked points at each level, per bin.
    """

    edges: np.ndarray
    quantiles: np.ndarray

    def __post_init__(self) -> None:
        self.edges = np.asarray(self.edges, dtype=np.float64).reshape(-1)
        self.quantiles = np.asarray(self.quantiles, dtype=np.float64)
        if self.quantiles.ndim != 2 or len(self.quantiles) != len(self.edges) + 1:
            raise ValueError(f"quantiles must be (len(edges) + 1, K) = ({len(self.edges) + 1}, K), got "
                             f"{self.quantiles.shape}")  # fmt: skip
        if (
            not (np.isfinite(self.edges).all() and np.isfinite(self.quantiles).all())
            or (np.diff(self.edges) <= 0).any()
        ):
            raise ValueError("next-tracked edges must be finite and increasing, its quantiles finite")

    @classmethod
    def fit(
        cls, kept: Any, next_tracked: Any, bins: int = NEXT_TRACKED_BINS, levels: tuple = NEXT_TRACKED_LEVELS
    ) -> NextTracked:
        """Fit to the count kept by each logged step that kept the tracker ``(N,)`` and the next frame's tracked
        points ``(N,)``: edges at ``bins`` equal shares of the counts kept (ties merged), quantiles per bin.

        :raises ValueError: mismatched, empty or non-finite input.
        """
        kept, after = np.asarray(kept, dtype=np.float64).reshape(-1), np.asarray(next_tracked, dtype=np.float64)
        if kept.shape != after.shape or not len(kept) or not (np.isfinite(kept).all() and np.isfinite(after).all()):
            raise ValueError(f"need N finite counts kept and N tracked after, got {kept.shape} and {after.shape}")
        edges = np.unique(np.quantile(kept, np.linspace(0.0, 1.0, bins + 1)[1:-1]))
        while True:
            bin_of = np.searchsorted(edges, kept, side="right")
            empty = np.flatnonzero(np.bincount(bin_of, minlength=len(edges) + 1) == 0)
            if not len(empty):
                break
            # Ties (many steps keeping none) leave a bin empty: merge it into the bin above (the top one, below).
            edges = np.delete(edges, min(int(empty[0]), len(edges) - 1))
        return cls(edges, np.array([np.quantile(after[bin_of == b], levels) for b in range(len(edges) + 1)]))

    def draws(self, kept: Any) -> np.ndarray:
        """Equally likely tracked points of the next frame after steps keeping ``kept``: ``(*kept.shape, K)``."""
        return self.quantiles[np.searchsorted(self.edges, np.asarray(kept, dtype=np.float64), side="right")]


def _expand(features: np.ndarray, degree: int) -> np.ndarray:
    from sklearn.preprocessing import PolynomialFeatures

    x = np.asarray(features, dtype=np.float64).copy()
    counts = [k for k in COUNT_COLUMNS if k < x.shape[-1]]
    x[..., counts] = np.log1p(np.maximum(x[..., counts], 0.0))  # a point missing matters more among few
    flat = x.reshape(-1, x.shape[-1])
    expanded = PolynomialFeatures(degree, include_bias=False).fit_transform(flat)
    return expanded.reshape(*x.shape[:-1], -1)


@dataclass
class FailureModel:
    """``P(loss | features)`` by logistic regression.

    :param degree: degree of the feature products.
    :param mean: the standardiser's mean of the expanded features.
    :param scale: its scale.
    :param coef: the regression's coefficients.
    :param intercept: its intercept.
    :param step_risk: the loss probability of a step that takes the safest action, averaged over the training
        states (:meth:`with_step_risk`): what one more step of a route costs; NaN until set.
    :param next_tracked: the next frame's tracked points after a step, as logged (:class:`NextTracked`), for
        pricing a look-ahead's later steps; None: a look-ahead takes the tracked points to persist.
    """

    degree: int
    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    step_risk: float = float("nan")
    next_tracked: NextTracked | None = None

    @classmethod
    def fit(cls, features: Any, failed: Any, degree: int = DEGREE) -> FailureModel:
        """Fit to the features of the actions taken ``(N, k)`` and whether each lost the tracker ``(N,)``.

        :raises ValueError: mismatched or non-finite input, or labels of one class only.
        """
        from sklearn.linear_model import LogisticRegression
        from sklearn.preprocessing import StandardScaler

        x = np.asarray(features, dtype=np.float64)
        y = np.asarray(failed, dtype=bool).reshape(-1)
        if x.ndim != 2 or len(x) != len(y) or not len(y):
            raise ValueError(f"need features (N, k) and N labels, got {x.shape} and {y.shape}")
        if not np.isfinite(x).all():
            raise ValueError(f"{int((~np.isfinite(x)).any(axis=1).sum())} transitions have non-finite features")
        if y.all() or not y.any():
            raise ValueError(f"a failure model needs failing and surviving transitions, got {int(y.sum())} of {len(y)}")
        expanded = _expand(x, degree)
        scaler = StandardScaler().fit(expanded)
        regression = LogisticRegression(max_iter=5000).fit(scaler.transform(expanded), y)
        return cls(degree, scaler.mean_, scaler.scale_, regression.coef_.reshape(-1), float(regression.intercept_[0]))

    def probabilities(self, features: Any) -> np.ndarray:
        """Predicted loss probability of each row of ``features`` ``(..., k)``: shape ``(...)``."""
        expanded = _expand(np.asarray(features, dtype=np.float64), self.degree)
        if expanded.shape[-1] != len(self.coef):
            raise ValueError(f"features of shape {np.shape(features)} do not fit a failure model of "
                             f"{len(self.coef)} expanded features")  # fmt: skip
        z = (expanded - self.mean) / self.scale
        return 1.0 / (1.0 + np.exp(-(z @ self.coef + self.intercept)))

    def with_step_risk(self, every_action: Any) -> FailureModel:
        """Set :attr:`step_risk` from the features of every action in each training state ``(N, n_actions, k)``:
        the mean over the states of the least predicted loss probability, at least ``1 / N``: N transitions do
        not resolve a rate below one in N, and a lower price of a step would let any risk outweigh any detour.
        Returns self."""
        safest = self.probabilities(every_action).min(axis=-1)
        risk = max(float(np.mean(safest)), 1.0 / safest.size)
        if not 0.0 < risk < 1.0:
            raise ValueError(f"the safest actions' mean loss probability must lie in (0, 1), got {risk}")
        self.step_risk = risk
        return self

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Its parameters as arrays, for a ``.npz`` (:meth:`from_arrays` rebuilds it)."""
        arrays = {
            "failure_degree": np.array(self.degree),
            "failure_mean": self.mean,
            "failure_scale": self.scale,
            "failure_coef": self.coef,
            "failure_intercept": np.array(self.intercept),
            "failure_step_risk": np.array(self.step_risk),
        }
        if self.next_tracked is not None:
            arrays["failure_next_tracked_edges"] = self.next_tracked.edges
            arrays["failure_next_tracked_quantiles"] = self.next_tracked.quantiles
        return arrays

    @classmethod
    def from_arrays(cls, arrays: Any) -> FailureModel:
        """The model :meth:`to_arrays` wrote.

        :raises ValueError: missing, mis-shaped or non-finite parameters.
        """
        try:
            model = cls(
                int(arrays["failure_degree"]),
                np.asarray(arrays["failure_mean"], dtype=np.float64),
                np.asarray(arrays["failure_scale"], dtype=np.float64),
                np.asarray(arrays["failure_coef"], dtype=np.float64),
                float(arrays["failure_intercept"]),
                float(arrays["failure_step_risk"]),
                NextTracked(arrays["failure_next_tracked_edges"], arrays["failure_next_tracked_quantiles"])
                if "failure_next_tracked_edges" in arrays
                else None,
            )
        except KeyError as err:
            raise ValueError(f"failure model parameter {err} is missing") from err
        n = len(model.coef)
        if model.mean.shape != (n,) or model.scale.shape != (n,):
            raise ValueError(f"failure model arrays disagree: {model.mean.shape}, {model.scale.shape}, ({n},)")
        values = (model.mean, model.scale, model.coef, model.intercept)
        if not all(np.isfinite(v).all() for v in values):
            raise ValueError("failure model parameters must be finite")
        if not 0.0 < model.step_risk < 1.0:
            raise ValueError(f"failure model step_risk must lie in (0, 1), got {model.step_risk}")
        return model
