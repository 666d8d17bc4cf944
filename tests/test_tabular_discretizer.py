import numpy as np
import pytest

from sb3_slamirl.envs import ActiveSlamEnv, TableOneDiscretizer, TableOneWrapper, decode_action, encode_action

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
    env = TableOneWrapper(ActiveSlamEnv("map1", width=160, height=120, frames_per_step=2))
    assert env.observation_space.n == 20 and env.action_space.n == 40
    obs, _ = env.reset(seed=0)
    assert obs == 0
    obs, _, _, _, info = env.step(3)
    assert 0 <= obs < 20 and D.action(info["env_action"]) == 3
    assert abs(info["delta_theta_deg"]) == pytest.approx(4.5)
    env.close()
