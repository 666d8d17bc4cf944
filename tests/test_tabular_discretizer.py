import numpy as np
import pytest

from sb3_slamirl.envs import (
    ActiveSlamEnv,
    RichDiscretizer,
    TableOneDiscretizer,
    decode_action,
    encode_action,
    fit_fov_cap,
)
from sb3_slamirl.policies import DiscretizedEnv

D = TableOneDiscretizer()


def test_state_bins_are_thirty_features_wide():
    for delta_fov, expected in [(0, 0), (29, 0), (30, 1), (299, 9), (570, 19), (599, 19), (600, 19)]:
        assert D.state(np.array([delta_fov / 600, 0.5], dtype=np.float32)) == expected, delta_fov
    assert D.state({"vector": np.array([0.5]), "image": None}) == 10
    assert D.n_states * D.n_actions == 800


def test_signed_turns_fold_onto_their_magnitude():
    for turn in np.arange(-27, 27.1, 1.5):
        forward, backward = encode_action(1, turn), encode_action(-1, turn)
        k = round(abs(turn) / 1.5)
        assert D.action(forward) == k and D.action(backward) == 20 + k
        assert D.action(encode_action(1, -turn)) == D.action(forward)


def test_env_actions_invert_action():
    for t in range(40):
        actions = D.env_actions(t)
        assert len(actions) == (1 if t % 20 == 0 else 2)
        if t % 20 < 19:
            assert all(D.action(a) == t for a in actions)
        else:
            # No env turn reaches 28.5°: bin 19 executes as the largest turn, 27°.
            assert sorted(abs(decode_action(a)[1]) for a in actions) == [27.0, 27.0]
        assert all(decode_action(a)[0] == (1 if t < 20 else -1) for a in actions)


@pytest.mark.parametrize("bad", [-1, 40, 1.5])
def test_tabular_actions_outside_the_table_are_rejected(bad):
    with pytest.raises(ValueError, match=r"outside Discrete\(40\): valid 0\.\.39"):
        D.env_actions(bad)


def test_wrapper_exposes_table_one():
    env = DiscretizedEnv(ActiveSlamEnv("map1", width=160, height=120, frames_per_step=2), D)
    assert env.observation_space.n == 20 and env.action_space.n == 40
    obs, _ = env.reset(seed=0)
    assert obs == 0
    obs, _, _, _, info = env.step(3)
    assert 0 <= obs < 20 and D.action(info["env_action"]) == 3
    assert abs(info["delta_theta_deg"]) == pytest.approx(4.5)
    env.close()


def test_a_fitted_cap_narrows_the_bins():
    # A tracker whose overlap stays under 100 features: the paper's cap puts every step in bins 0-3.
    overlaps = np.random.default_rng(0).gamma(2.0, 15.0, size=2000)
    cap = fit_fov_cap(overlaps)
    assert cap % 20 == 0 and np.quantile(overlaps, 0.99) <= cap < np.quantile(overlaps, 0.99) + 20
    fitted = TableOneDiscretizer(cap)
    states = [fitted.state(np.array([d / 600, 0.0])) for d in np.round(overlaps)]
    paper = [D.state(np.array([d / 600, 0.0])) for d in np.round(overlaps)]
    assert len(set(paper)) <= 6 < len(set(states)) == 20
    assert fitted.state(np.array([1.0, 0.0])) == 19 and TableOneDiscretizer(600).fov_cap == D.fov_cap
    with pytest.raises(ValueError, match="fov_cap must be an integer in \\[20, 600\\], got 601"):
        TableOneDiscretizer(601)
    with pytest.raises(ValueError, match="no finite"):
        fit_fov_cap([np.nan])


def test_a_discretizer_saved_before_fitted_caps_loads_with_the_papers_bins():
    import pickle

    old = TableOneDiscretizer(120)
    del old.fov_cap  # what a model saved before issue 14 holds: no attributes, the bins of 600
    assert vars(old) == {}
    loaded = pickle.loads(pickle.dumps(old))
    assert loaded.fov_cap == 600 and loaded.state(np.array([45 / 600, 0.0])) == D.state(np.array([45 / 600, 0.0]))
    fitted = pickle.loads(pickle.dumps(TableOneDiscretizer(120)))
    assert fitted.fov_cap == 120  # a saved cap is kept


def test_rich_state_tells_apart_what_delta_fov_alone_cannot():
    rich = RichDiscretizer(inlier_edges=[60, 150])
    assert rich.n_states == 3 * 2 * 7 and rich.n_actions == 2 * 7
    # The same ΔFOV with 45 and with 300 points tracked: one Table 1 state, two rich states.
    few, many = np.zeros(14), np.zeros(14)
    few[[0, 1]], many[[0, 1]] = (40 / 600, 45 / 600), (40 / 600, 300 / 600)
    assert D.state(few) == D.state(many) and rich.state(few) != rich.state(many)
    # After a 20° left turn and after a 20° right turn: one Table 1 state, two rich states.
    left, right = many.copy(), many.copy()
    left[[6, 7]], right[[6, 7]] = (1, 20 / 30), (1, -20 / 30)
    assert D.state(left) == D.state(right) and rich.state(left) != rich.state(right)
    assert rich.state(many) == (2 * 2 + 0) * 7 + 3  # most tracked, forward, straight (a reset counts as forward)
    backward = many.copy()
    backward[[6, 7]] = (-1, 1.5 / 30)  # 1.5° falls in the straight bin [-1.5°, 1.5°]
    assert rich.state(backward) == (2 * 2 + 1) * 7 + 3
    # Signed columns in the state's turn bins: a left and a right turn of one size are two cells, unlike Table 1's.
    assert rich.action(encode_action(-1, 4.5)) != rich.action(encode_action(-1, -4.5))
    assert D.action(encode_action(-1, 4.5)) == D.action(encode_action(-1, -4.5))
    assert rich.action(encode_action(1, 0.0)) == 3 and rich.action(encode_action(-1, 27.0)) == 7 + 6
    assert all(a in rich.env_actions(rich.action(a)) for a in range(74))
    assert sum(len(rich.env_actions(t)) for t in range(rich.n_actions)) == 74
    states = np.array([rich.state(o) for o in (few, many, left, right, backward)])
    np.testing.assert_array_equal(rich.states(np.stack([few, many, left, right, backward])), states)
    # The fill's features: one row per cell; after a straight step, the sharpest turns change the motion most.
    features = rich.cell_features()
    assert features.shape == (rich.n_states * 14, rich.n_states + 14 + 5)
    straight = features[rich.state(many) * 14 : (rich.state(many) + 1) * 14, rich.n_states + 14]
    assert straight[3] == 0 and set(np.flatnonzero(straight == straight.max())) == {0, 6, 7, 13}
    obs = np.zeros((200, 14))
    obs[:, 1] = np.tile([30, 90, 300], 67)[:200] / 600
    fitted = RichDiscretizer.from_data(obs, inlier_quantiles=(0.2, 0.5))
    assert fitted.n_states == 42 and len({fitted.state(o) for o in obs}) == 3
    with pytest.raises(ValueError, match="increasing"):
        RichDiscretizer([50, 50])
    with pytest.raises(ValueError, match="observations must be"):
        RichDiscretizer.from_data(np.zeros(5))
