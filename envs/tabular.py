"""The paper's Table 1 discretisation of states and actions, and a richer state beyond the paper.

State: ΔFOV over 0 to ``fov_cap`` in 20 equal bins (read from observation index 0,
``min(ΔFOV, 600) / 600``); the paper's cap is 600 (bins of 30 features), but a tracker whose
overlap rarely passes a few dozen features puts nearly every step in the first bins, so the cap
can be fitted to the data's overlap (:func:`fit_fov_cap`). Action: direction (forward, backward) ×
|Δθ| over 0 to 30° in 20 bins of 1.5°. Signed turns fold onto their magnitude, so a left and a
right turn of the same size share a Q cell: 20 states × 40 actions = 800 entries, as in Table 1.

Tabular action ``t``: direction forward for ``t < 20`` and backward otherwise; |Δθ| bin ``t % 20``.
Bin ``k`` holds turns with ``1.5 k <= |Δθ| < 1.5 (k + 1)``. The env's turns are 0° to 27°, so bins 0
to 18 each hold one magnitude (bin 0: straight; bins 1 to 18: ±1.5 k°); bin 19 (28.5° to 30°) holds
none and executes as the largest turn, 27°.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_slamirl.envs.actions import N_ACTIONS, N_TURNS, TURNS_DEG
from sb3_slamirl.features import DELTA_THETA_RANGE_DEG, FOV_CAP

N_STATE_BINS = 20
"""ΔFOV bins (Table 1)."""

N_TURN_BINS = 20
"""|Δθ| bins per direction (Table 1)."""

TURN_BIN_DEG = DELTA_THETA_RANGE_DEG / N_TURN_BINS
"""Width of a |Δθ| bin: 1.5°."""


def fit_fov_cap(delta_fov: Any, quantile: float = 0.99) -> int:
    """A ΔFOV cap fitted to logged overlaps: their ``quantile``, rounded up to a multiple of the 20 bins.

    :param delta_fov: ΔFOV counts of logged steps (e.g. a dataset's next observations × 600).
    :param quantile: the share of steps that fall under the cap.
    :return: a cap in [20, 600].
    :raises ValueError: no finite values, or a quantile outside (0, 1].
    """
    values = np.asarray(delta_fov, dtype=np.float64).reshape(-1)
    values = values[np.isfinite(values)]
    if not len(values):
        raise ValueError("no finite ΔFOV values to fit the cap to")
    if not 0.0 < quantile <= 1.0:
        raise ValueError(f"quantile must be in (0, 1], got {quantile}")
    cap = N_STATE_BINS * int(np.ceil(np.quantile(values, quantile) / N_STATE_BINS))
    return int(np.clip(cap, N_STATE_BINS, FOV_CAP))


class TableOneDiscretizer:
    """Maps env observations and ``Discrete(74)`` env actions onto Table 1's 20 states and 40 actions.

    :param fov_cap: ΔFOV at and above which a step falls in the last state bin; the 20 bins are
        ``fov_cap / 20`` features wide. 600 is the paper's; :func:`fit_fov_cap` fits one to the data.
    """

    n_actions = 2 * N_TURN_BINS

    def __init__(self, fov_cap: int = FOV_CAP) -> None:
        if isinstance(fov_cap, bool) or int(fov_cap) != fov_cap or not N_STATE_BINS <= fov_cap <= FOV_CAP:
            raise ValueError(f"fov_cap must be an integer in [{N_STATE_BINS}, {FOV_CAP}], got {fov_cap!r}")
        self.fov_cap = int(fov_cap)
        self.n_states = N_STATE_BINS

    def __repr__(self) -> str:
        return f"{type(self).__name__}(fov_cap={self.fov_cap})"

    def fov_bin(self, obs: Any) -> int:
        """ΔFOV bin (0 to 19) of an env observation (a vector, or a dict with ``"vector"``).

        :param obs: the env's observation; index 0 is ``min(ΔFOV, 600) / 600``.
        """
        value = _vector(obs)[0]
        # ΔFOV is a count: recover it before binning, so float32 rounding of k/600 cannot drop a bin.
        delta_fov = round(value * FOV_CAP)
        return int(np.clip(delta_fov * N_STATE_BINS // self.fov_cap, 0, N_STATE_BINS - 1))

    def state(self, obs: Any) -> int:
        """The table row of an env observation: its ΔFOV bin.

        :param obs: the env's observation; index 0 is ``min(ΔFOV, 600) / 600``.
        """
        return self.fov_bin(obs)

    def turn_bin(self, turn_deg: float) -> int:
        """|Δθ| bin (0 to 19) of a signed heading change in degrees.

        :param turn_deg: heading change, degrees; magnitudes beyond 30° fall into the last bin.
        """
        return int(min(np.floor(abs(turn_deg) / TURN_BIN_DEG + 1e-6), N_TURN_BINS - 1))

    def action(self, env_action: int) -> int:
        """Tabular action (0 to 39) of an env action (0 to 73).

        :param env_action: index of the env's ``Discrete(74)``: forward for ``a < 37``, turn ``TURNS_DEG[a % 37]``.
        """
        a = _check(env_action, N_ACTIONS, "env action")
        backward = a >= N_TURNS
        return int(backward) * N_TURN_BINS + self.turn_bin(TURNS_DEG[a % N_TURNS])

    def env_actions(self, tabular_action: int) -> np.ndarray:
        """The env actions a tabular action stands for: two signed turns, one for bin 0 (straight),
        and the ±27° turns for bin 19, which no env turn reaches.

        :param tabular_action: index 0 to 39.
        :return: int64 array of env action indices.
        """
        t = _check(tabular_action, 2 * N_TURN_BINS, "tabular action")
        direction_offset = N_TURNS if t >= N_TURN_BINS else 0
        k = min(t % N_TURN_BINS, round(TURNS_DEG[-1] / TURN_BIN_DEG))
        turns = np.flatnonzero(np.isclose(np.abs(TURNS_DEG), k * TURN_BIN_DEG))
        return (direction_offset + turns).astype(np.int64)


class RichDiscretizer(TableOneDiscretizer):
    """Table 1's actions over a richer state, beyond the paper: ΔFOV bin × tracked-points bin.

    ΔFOV alone cannot tell a step that kept 40 of 300 tracked points from one that kept 40 of 45;
    the number of pose inliers of the last frame (observation index 1) can. The state is the ΔFOV
    bin among ``n_fov_bins`` equal bins up to ``fov_cap``, times the tracked-points bin cut at
    ``inlier_edges`` (a count equal to an edge falls below it).

    :param fov_cap: ΔFOV of the last bin, as in :class:`TableOneDiscretizer`.
    :param inlier_edges: increasing tracked-point counts that cut the bins, e.g. the data's terciles.
    :param n_fov_bins: ΔFOV bins, at most 20 (fewer keep the larger table filled from the same data).
    """

    def __init__(self, fov_cap: int, inlier_edges: Any, n_fov_bins: int = 10) -> None:
        super().__init__(fov_cap)
        edges = np.asarray(inlier_edges, dtype=np.float64).reshape(-1)
        if not len(edges) or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
            raise ValueError(f"inlier_edges must be finite and increasing, got {inlier_edges!r}")
        if int(n_fov_bins) != n_fov_bins or not 1 <= n_fov_bins <= N_STATE_BINS:
            raise ValueError(f"n_fov_bins must be an integer in [1, {N_STATE_BINS}], got {n_fov_bins!r}")
        self.inlier_edges = edges
        self.n_fov_bins = int(n_fov_bins)
        self.n_states = self.n_fov_bins * (len(edges) + 1)

    @classmethod
    def from_data(
        cls, observations: Any, next_observations: Any, n_fov_bins: int = 10, n_inlier_bins: int = 3
    ) -> RichDiscretizer:
        """Cuts fitted to logged transitions: the ΔFOV cap by :func:`fit_fov_cap`, the tracked-points
        bins at equal-count quantiles of the observed states.

        :param observations: the dataset's observations ``(N, 14)``.
        :param next_observations: its next observations, whose ΔFOV the steps produced.
        :param n_fov_bins: ΔFOV bins.
        :param n_inlier_bins: tracked-points bins.
        """
        obs = np.asarray(observations, dtype=np.float64)
        nxt = np.asarray(next_observations, dtype=np.float64)
        tracked = np.round(obs[:, 1] * FOV_CAP)
        edges = np.unique(np.quantile(tracked, np.linspace(0, 1, n_inlier_bins + 1)[1:-1]))
        return cls(fit_fov_cap(np.round(nxt[:, 0] * FOV_CAP)), edges, n_fov_bins)

    def __repr__(self) -> str:
        edges = self.inlier_edges.tolist()
        return f"{type(self).__name__}(fov_cap={self.fov_cap}, inlier_edges={edges}, n_fov_bins={self.n_fov_bins})"

    def state(self, obs: Any) -> int:
        """The table row of an env observation: ΔFOV bin × tracked-points bin.

        :param obs: the env's observation; index 0 is the capped ΔFOV, index 1 the tracked points / 600.
        """
        vector = _vector(obs)
        delta_fov = round(vector[0] * FOV_CAP)
        fov = int(np.clip(delta_fov * self.n_fov_bins // self.fov_cap, 0, self.n_fov_bins - 1))
        tracked = int(np.searchsorted(self.inlier_edges, round(vector[1] * FOV_CAP), side="left"))
        return fov * (len(self.inlier_edges) + 1) + tracked


def _vector(obs: Any) -> np.ndarray:
    vector = np.asarray(obs["vector"] if isinstance(obs, dict) else obs, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(vector[:2])):
        raise ValueError(f"observation indices 0 and 1 must be finite, got {vector[:2]}")
    return vector


def _check(value: Any, n: int, label: str) -> int:
    if isinstance(value, np.ndarray):
        value = value.item()
    if isinstance(value, bool) or int(value) != value or not 0 <= int(value) < n:
        raise ValueError(f"{label} {value!r} is outside Discrete({n}): valid 0..{n - 1}")
    return int(value)
