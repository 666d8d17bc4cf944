"""Choose the SLAM-safety threshold on Q from labelled training transitions.

An action is predicted to break SLAM when ``Q(s, a) < threshold``. The paper picks the threshold
that "maximises the true predictions and minimises the false predictions" on the data the Q-values
were learnt from. We read that as maximising Youden's J = TPR − FPR over every threshold that
separates two observed Q-values. J is 2 × balanced accuracy − 1, so both criteria pick the same
threshold; unlike plain accuracy, neither is dominated by the many transitions that did not fail.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class ThresholdChoice:
    """The chosen threshold and how well it predicts failure on the training data.

    :param threshold: actions with ``Q < threshold`` are unsafe.
    :param tpr: share of failing transitions predicted to fail (sensitivity).
    :param fpr: share of surviving transitions predicted to fail.
    :param youden_j: ``tpr - fpr``.
    :param balanced_accuracy: ``(tpr + 1 - fpr) / 2``.
    :param n_failures: transitions after which the tracker was lost.
    :param n_transitions: all transitions.
    """

    threshold: float
    tpr: float
    fpr: float
    youden_j: float
    balanced_accuracy: float
    n_failures: int
    n_transitions: int

    def to_dict(self) -> dict[str, float | int]:
        """The fields as a plain dict, for JSON."""
        return asdict(self)


def choose_threshold(q_taken: np.ndarray, failed: np.ndarray) -> ThresholdChoice:
    """The threshold on Q that best separates failing from surviving transitions.

    :param q_taken: Q(s, a) of the action taken in each transition.
    :param failed: whether the tracker was lost after each transition.
    :raises ValueError: on mismatched or empty input, non-finite Q, or labels of one class only.
    """
    q = np.asarray(q_taken, dtype=float).ravel()
    y = np.asarray(failed, dtype=bool).ravel()
    if len(q) != len(y) or len(q) == 0:
        raise ValueError(f"need equally many Q-values and labels, got {len(q)} and {len(y)}")
    if not np.isfinite(q).all():
        raise ValueError(f"{int((~np.isfinite(q)).sum())} Q-values are not finite")
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        raise ValueError(
            "threshold selection needs both failing and surviving transitions, "
            f"got {n_pos} failing and {n_neg} surviving"
        )
    values = np.unique(q)
    # Candidates: below every value, between each neighbouring pair, above every value.
    gaps = np.diff(values)
    below, above = values[0] - (gaps.min() if len(gaps) else 1.0), values[-1] + (gaps.min() if len(gaps) else 1.0)
    candidates = np.concatenate([[below], (values[:-1] + values[1:]) / 2.0, [above]])
    order = np.argsort(q, kind="stable")
    q_sorted, y_sorted = q[order], y[order]
    # Failures predicted = transitions with q < candidate; counted by a cumulative sum over sorted q.
    n_below = np.searchsorted(q_sorted, candidates, side="left")
    cum_pos = np.concatenate([[0], np.cumsum(y_sorted)])
    tp = cum_pos[n_below]
    fp = n_below - tp
    tpr, fpr = tp / n_pos, fp / n_neg
    j = tpr - fpr
    best = int(np.argmax(j))  # the first maximum: the lowest threshold, so the fewest false alarms
    return ThresholdChoice(
        threshold=float(candidates[best]),
        tpr=float(tpr[best]),
        fpr=float(fpr[best]),
        youden_j=float(j[best]),
        balanced_accuracy=float((tpr[best] + 1.0 - fpr[best]) / 2.0),
        n_failures=n_pos,
        n_transitions=len(q),
    )
