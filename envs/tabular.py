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

:class:`RichDiscretizer` goes beyond the paper: tracked points × the last motion, over the env's
signed actions. :class:`CellDiscretizer` goes further: a cell of each (state, action) pair from what the
logged data shows predicts tracker loss (the change of turn, a reversal, the overlap the action is
predicted to keep, the tracked points), for :class:`~sb3_slamirl.policies.CellQ`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_slamirl.envs.actions import N_ACTIONS, N_TURNS, ODOM_TURN_SCALE_DEG, TURNS_DEG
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
    n_states = N_STATE_BINS
    # What a model saved before the cap could be fitted (issue 14) reads: it binned with the paper's 600.
    fov_cap = FOV_CAP

    def __init__(self, fov_cap: int = FOV_CAP) -> None:
        if isinstance(fov_cap, bool) or int(fov_cap) != fov_cap or not N_STATE_BINS <= fov_cap <= FOV_CAP:
            raise ValueError(f"fov_cap must be an integer in [{N_STATE_BINS}, {FOV_CAP}], got {fov_cap!r}")
        self.fov_cap = int(fov_cap)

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


LAST_TURN_EDGES_DEG = (-17.25, -9.75, -2.25, 2.25, 9.75, 17.25)
"""Edges of the rich state's bins of signed turns, between the env's 1.5° steps so the bins mirror each
other: 7 bins, [-1.5°, 1.5°] the straight one, [18°, 27°] the sharpest."""


class RichDiscretizer:
    """A state beyond the paper's: tracked points × the last motion, over signed actions.

    The logged data says what breaks our tracker: a step that changes the turn by more than 20°
    from the step before fails 5 to 10 times as often as one that keeps it (its motion model
    predicts the next frame from the last motion), and a frame with few pose inliers is close to
    LOST whatever comes next. Table 1's ΔFOV alone sees neither, and its columns fold left and
    right turns together, which cannot tell turning on from turning back. So:

    - the state is the tracked-points bin of the last frame (observation index 1, cut at
      ``inlier_edges``) × the last step's direction (observation index 6; the reset's careful
      motion counts as forward) × its signed turn (index 7) in the bins of ``turn_edges_deg``;
    - the columns are direction × signed turn in the same bins, so a state and a column meet in
      how much the motion changes.

    The next state after an action is known but for the tracked points: the planner's look-ahead
    uses that (:class:`sb3_slamirl.navigation.planners.SlamSafePlanner`). For the cells the data
    visits rarely, :meth:`cell_features` gives the SGD fill a model of how failures arise.

    :param inlier_edges: increasing tracked-point counts that cut the bins (a count equal to an edge
        falls below it), e.g. the data's quantiles (:meth:`from_data`).
    :param turn_edges_deg: increasing signed-turn edges of the last step, degrees.
    """

    def __init__(self, inlier_edges: Any, turn_edges_deg: Any = LAST_TURN_EDGES_DEG) -> None:
        self.inlier_edges = _increasing(inlier_edges, "inlier_edges")
        self.turn_edges_deg = _increasing(turn_edges_deg, "turn_edges_deg")
        self.n_inlier_bins = len(self.inlier_edges) + 1
        self.n_turn_bins = len(self.turn_edges_deg) + 1
        self.n_states = self.n_inlier_bins * 2 * self.n_turn_bins
        self.n_actions = 2 * self.n_turn_bins
        turn_bins = self._turn_bins(TURNS_DEG)
        self._columns = np.concatenate([turn_bins, self.n_turn_bins + turn_bins])  # of the 74 env actions
        if len(np.unique(self._columns)) != self.n_actions:
            raise ValueError(f"turn_edges_deg {self.turn_edges_deg.tolist()} leave a bin that no env turn falls in")

    @classmethod
    def from_data(cls, observations: Any, inlier_quantiles: Any = (0.1, 0.5)) -> RichDiscretizer:
        """Tracked-points bins cut at quantiles of logged observations: by default the frames with the
        fewest inliers (the tenth that fail most), and the rest split at the median.

        :param observations: the dataset's observations ``(N, 14)``.
        :param inlier_quantiles: increasing quantiles in (0, 1) of the tracked points.
        """
        obs = np.asarray(observations, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] < 8 or not len(obs):
            raise ValueError(f"observations must be (N, 14) env vectors, got shape {obs.shape}")
        tracked = np.round(obs[:, 1] * FOV_CAP)
        return cls(np.unique(np.quantile(tracked, np.asarray(inlier_quantiles, dtype=np.float64))))

    def __repr__(self) -> str:
        edges, turns = self.inlier_edges.tolist(), self.turn_edges_deg.tolist()
        return f"{type(self).__name__}(inlier_edges={edges}, turn_edges_deg={turns})"

    def state(self, obs: Any) -> int:
        """The table row of an env observation: tracked-points bin × last direction × last-turn bin.

        :param obs: the env's observation (indices 1, 6 and 7 are read).
        """
        return int(self.states(_vector(obs)[None, :])[0])

    def states(self, batch: Any) -> np.ndarray:
        """:meth:`state` of each row of a batch of observations ``(N, 14)``."""
        vectors = np.asarray(batch, dtype=np.float64).reshape(len(batch), -1)
        if not np.all(np.isfinite(vectors[:, [1, 6, 7]])):
            raise ValueError("observation indices 1, 6 and 7 must be finite")
        tracked = np.searchsorted(self.inlier_edges, np.round(vectors[:, 1] * FOV_CAP), side="left")
        backward = (vectors[:, 6] < 0).astype(np.int64)
        turn = self._turn_bins(vectors[:, 7] * ODOM_TURN_SCALE_DEG)
        return (tracked * 2 + backward) * self.n_turn_bins + turn

    def _turn_bins(self, turns_deg: np.ndarray) -> np.ndarray:
        # Rounded first: a turn read back from float32 (k · 1.5° / 30°) must not slip across an edge.
        return np.searchsorted(self.turn_edges_deg, np.round(turns_deg, 6), side="left")

    def action(self, env_action: int) -> int:
        """The column of an env action: direction × signed-turn bin (backward from ``n_turn_bins``).

        :param env_action: index of the env's ``Discrete(74)``.
        """
        return int(self._columns[_check(env_action, N_ACTIONS, "env action")])

    def env_actions(self, tabular_action: int) -> np.ndarray:
        """The env actions of a column: every signed turn of its bin, in its direction."""
        return np.flatnonzero(self._columns == _check(tabular_action, self.n_actions, "tabular action"))

    def cell_features(self) -> np.ndarray:
        """Regression features of every table cell ``(n_states * n_actions, k)``, row-major like the table.

        One-hot state and action (the paper's additive fill) plus how the action changes the last
        motion: the turn change between the bins' middles (and its square), a reversal, and both
        scaled by a low-inlier state, so the fill can carry what the well-visited cells show about
        motion changes to the rare ones.
        """
        s_idx, a_idx = np.divmod(np.arange(self.n_states * self.n_actions), self.n_actions)
        centres = np.array([TURNS_DEG[self._columns[:N_TURNS] == k].mean() for k in range(self.n_turn_bins)])
        change = np.abs(centres[a_idx % self.n_turn_bins] - centres[s_idx % self.n_turn_bins]) / DELTA_THETA_RANGE_DEG
        reversal = (a_idx // self.n_turn_bins != (s_idx // self.n_turn_bins) % 2).astype(np.float64)
        low = (s_idx // (2 * self.n_turn_bins) == 0).astype(np.float64)
        one_hot = np.zeros((len(s_idx), self.n_states + self.n_actions))
        one_hot[np.arange(len(s_idx)), s_idx] = 1.0
        one_hot[np.arange(len(s_idx)), self.n_states + a_idx] = 1.0
        motion = np.stack([change, change**2, reversal, low * change, low * reversal], axis=1)
        return np.concatenate([one_hot, motion], axis=1)


def _increasing(values: Any, label: str) -> np.ndarray:
    edges = np.asarray(values, dtype=np.float64).reshape(-1)
    if not len(edges) or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
        raise ValueError(f"{label} must be finite and increasing, got {values!r}")
    return edges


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


N_OBSERVATION = 14
"""Length of the env's vector observation; :func:`with_overlap` appends one predicted ΔFOV per env action."""

# The observation's tracked points, last direction and last turn (active_slam.OBSERVATION_NAMES, which imports this).
_TRACKED, _LAST_DIRECTION, _LAST_TURN = 1, 6, 7


def _kept(overlaps: np.ndarray, tracked: np.ndarray) -> np.ndarray:
    """The share of the tracked points each action keeps, ``(N, n_actions)`` in [0, 1] (0 with none tracked)."""
    return np.minimum(overlaps / np.maximum(tracked, 1.0)[:, None], 1.0)


def with_overlap(observations: Any, overlaps: Any) -> np.ndarray:
    """Observations with each env action's predicted ΔFOV appended: the input of a :class:`CellDiscretizer`.

    :param observations: env vector observations ``(N, 14)`` (or one ``(14,)``).
    :param overlaps: predicted ΔFOV per env action ``(N, 74)`` (or ``(74,)``), e.g. a dataset's
        ``predicted_overlap`` or :class:`~sb3_slamirl.envs.covisibility.OverlapSensor`'s.
    :return: float64 ``(N, 88)`` (or ``(88,)``).
    :raises ValueError: shapes that do not match.
    """
    obs = np.asarray(observations, dtype=np.float64)
    lap = np.asarray(overlaps, dtype=np.float64)
    single = obs.ndim == 1
    obs, lap = np.atleast_2d(obs), np.atleast_2d(lap)
    if obs.shape[1] != N_OBSERVATION or lap.shape != (len(obs), N_ACTIONS):
        raise ValueError(f"need observations (N, {N_OBSERVATION}) and overlaps (N, {N_ACTIONS}), "
                         f"got {obs.shape} and {lap.shape}")  # fmt: skip
    joined = np.concatenate([obs, lap], axis=1)
    return joined[0] if single else joined


TURN_CHANGE_QUANTILES = (1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6)
"""Where :meth:`CellDiscretizer.from_data` cuts the logged changes of turn: six bins of equal counts."""
KEPT_QUANTILES = (0.25, 0.5, 0.75)
"""Where it cuts the logged shares of its inliers each action taken was predicted to keep: four bins."""
INLIER_QUANTILES = (0.1, 0.5)
"""Where it cuts the logged tracked points: the tenth of frames with fewest, then the median."""


class CellDiscretizer:
    """Cells of (state, action) pairs for a Q learnt over what predicts tracker loss, beyond the paper.

    A pair's cell is the tracked-points bin of the last frame × whether the action reverses the last
    direction × the bin of its change of turn from the last step's × the bin of the share of the tracker's
    inliers it is predicted to keep in view (its predicted ΔFOV over the tracked points: a count could
    not exceed the tracked points, which would leave cells no data can reach). The tracker predicts each
    frame from the last motion, so a change of turn or a reversal moves the first frame of a step away from
    where it searches; an action that keeps few features in view loses them; a frame with few inliers is
    close to LOST whatever comes next. What each of these costs is
    learnt (:class:`~sb3_slamirl.policies.CellQ`), never set: the bins' edges are quantiles of the logged
    data (:meth:`from_data`). The reset's careful glide counts as a straight forward step.

    Its input is :func:`with_overlap`'s: the env's observation and each action's predicted ΔFOV.

    :param inlier_edges: increasing tracked-point counts that cut the bins (a count equal to an edge falls below it).
    :param turn_change_edges_deg: increasing |change of turn| edges, degrees.
    :param kept_edges: increasing edges of the share of inliers kept, in [0, 1].
    """

    n_actions = N_ACTIONS

    def __init__(self, inlier_edges: Any, turn_change_edges_deg: Any, kept_edges: Any) -> None:
        self.inlier_edges = _increasing(inlier_edges, "inlier_edges")
        self.turn_change_edges_deg = _increasing(turn_change_edges_deg, "turn_change_edges_deg")
        self.kept_edges = _increasing(kept_edges, "kept_edges")
        self.shape = (len(self.inlier_edges) + 1, 2, len(self.turn_change_edges_deg) + 1, len(self.kept_edges) + 1)
        self.n_cells = int(np.prod(self.shape))
        self._directions = np.where(np.arange(N_ACTIONS) < N_TURNS, 1.0, -1.0)
        self._turns = TURNS_DEG[np.arange(N_ACTIONS) % N_TURNS]

    @classmethod
    def from_data(cls, observations: Any, actions: Any, predicted_overlap: Any) -> CellDiscretizer:
        """Edges at quantiles of logged transitions: :data:`INLIER_QUANTILES` of the tracked points,
        :data:`TURN_CHANGE_QUANTILES` of the actions' changes of turn, :data:`KEPT_QUANTILES` of the
        shares of inliers the actions taken were predicted to keep.

        :param observations: the dataset's observations ``(N, 14)``.
        :param actions: its env actions ``(N,)``.
        :param predicted_overlap: its predicted ΔFOV per action before each step ``(N, 74)``.
        :raises ValueError: shapes that do not match, or no transitions.
        """
        obs = np.asarray(observations, dtype=np.float64)
        acts = np.asarray(actions, dtype=np.int64).reshape(-1)
        lap = np.asarray(predicted_overlap, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != N_OBSERVATION or not len(obs) or lap.shape != (len(obs), N_ACTIONS):
            raise ValueError(f"need observations (N, {N_OBSERVATION}) and overlaps (N, {N_ACTIONS}), "
                             f"got {obs.shape} and {lap.shape}")  # fmt: skip
        if acts.shape != (len(obs),) or acts.min() < 0 or acts.max() >= N_ACTIONS:
            raise ValueError(f"need {len(obs)} env actions in 0..{N_ACTIONS - 1}, got shape {acts.shape}")
        probe = cls([0.5], [0.5], [0.5])
        change = probe._turn_change(obs)[np.arange(len(obs)), acts]
        tracked = np.round(obs[:, _TRACKED] * FOV_CAP)
        kept = _kept(lap, tracked)[np.arange(len(obs)), acts]

        def edges(values: np.ndarray, quantiles: tuple[float, ...]) -> np.ndarray:
            cut = np.unique(np.quantile(values, quantiles))
            return cut if len(cut) else np.array([float(np.max(values)) + 1.0])

        return cls(
            edges(tracked, INLIER_QUANTILES),
            edges(change, TURN_CHANGE_QUANTILES),
            edges(kept, KEPT_QUANTILES),
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(inlier_edges={self.inlier_edges.tolist()}, "
            f"turn_change_edges_deg={self.turn_change_edges_deg.tolist()}, kept_edges={self.kept_edges.tolist()})"
        )

    def to_dict(self) -> dict[str, list[float]]:
        """The edges, JSON-ready (:meth:`from_dict` rebuilds it)."""
        return {
            "inlier_edges": self.inlier_edges.tolist(),
            "turn_change_edges_deg": self.turn_change_edges_deg.tolist(),
            "kept_edges": self.kept_edges.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CellDiscretizer:
        """The discretiser :meth:`to_dict` describes."""
        return cls(data["inlier_edges"], data["turn_change_edges_deg"], data["kept_edges"])

    def _turn_change(self, obs: np.ndarray) -> np.ndarray:
        last = np.where(obs[:, _LAST_DIRECTION] == 0, 0.0, obs[:, _LAST_TURN] * ODOM_TURN_SCALE_DEG)
        return np.abs(np.round(self._turns[None, :] - last[:, None], 6))

    def action_cells(self, inputs: Any) -> np.ndarray:
        """The cell of every env action in each state: ``(N, 74)`` int (``(74,)`` for one input).

        :param inputs: :func:`with_overlap` rows ``(N, 88)``, or one ``(88,)``.
        :raises ValueError: a wrong shape, or NaN in the fields read.
        """
        features, single = self._pair_features(inputs)
        count, reversal, change, kept = (features[..., k] for k in range(4))  # the kept count is not a cell's
        tracked = np.searchsorted(self.inlier_edges, count[:, 0], side="left")
        turn = np.searchsorted(self.turn_change_edges_deg, change, side="left")
        overlap = np.searchsorted(self.kept_edges, kept, side="left")
        _, n_rev, n_turn, n_overlap = self.shape
        cells = ((tracked[:, None] * n_rev + reversal.astype(np.int64)) * n_turn + turn) * n_overlap + overlap
        return cells[0] if single else cells

    def action_features(self, inputs: Any) -> np.ndarray:
        """What the cells are cut from, unbinned, and the count kept: ``(N, 74, 5)`` (``(74, 5)`` for one input),
        per action the tracked points, whether it reverses the last direction (0 or 1), its change of turn in
        degrees, the share of the inliers it is predicted to keep and their count (the inputs of a
        :class:`~sb3_slamirl.policies.FailureModel`: the tracker needs a count of inliers, whatever their share).

        :param inputs: :func:`with_overlap` rows ``(N, 88)``, or one ``(88,)``.
        :raises ValueError: a wrong shape, or NaN in the fields read.
        """
        features, single = self._pair_features(inputs)
        return features[0] if single else features

    def _pair_features(self, inputs: Any) -> tuple[np.ndarray, bool]:
        x = np.asarray(inputs, dtype=np.float64)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.shape[1] != N_OBSERVATION + N_ACTIONS:
            raise ValueError(f"need with_overlap inputs of {N_OBSERVATION + N_ACTIONS} values, got shape {x.shape}")
        obs, lap = x[:, :N_OBSERVATION], x[:, N_OBSERVATION:]
        if not (np.isfinite(obs[:, [_TRACKED, _LAST_DIRECTION, _LAST_TURN]]).all() and np.isfinite(lap).all()):
            raise ValueError("the tracked points, last motion and predicted overlaps must be finite")
        count = np.round(obs[:, _TRACKED] * FOV_CAP)
        last_direction = np.where(obs[:, _LAST_DIRECTION] < 0, -1.0, 1.0)
        reversal = (self._directions[None, :] != last_direction[:, None]).astype(np.float64)
        counts = np.broadcast_to(count[:, None], reversal.shape)
        kept = _kept(lap, count)
        return np.stack([counts, reversal, self._turn_change(obs), kept, kept * counts], axis=-1), single

    def cell_features(self) -> np.ndarray:
        """Regression features of every cell ``(n_cells, k)``: one-hot codes of its four bins, and their
        ranks and the ranks' products, so the SGD fill can carry a trend from well-visited cells to rare ones."""
        idx = np.array(np.unravel_index(np.arange(self.n_cells), self.shape)).T  # (n_cells, 4)
        one_hot = [np.eye(n)[idx[:, k]] for k, n in enumerate(self.shape)]
        ranks = idx / np.maximum(np.array(self.shape) - 1, 1)
        pairs = np.stack([ranks[:, i] * ranks[:, j] for i in range(4) for j in range(i + 1, 4)], axis=1)
        return np.concatenate([*one_hot, ranks, pairs], axis=1)
