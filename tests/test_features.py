import numpy as np
import pytest

from sb3_slamirl import FEATURE_NAMES
from sb3_slamirl.features import expert_reward, expert_reward_from_features, step_features


def test_feature_order_is_public_contract():
    assert FEATURE_NAMES == ("backward", "forward", "delta_theta", "delta_fov", "slam_failure")


def test_step_features_are_in_unit_box():
    phi = step_features(-1, -27.0, 900, True)
    np.testing.assert_allclose(phi, [1.0, 0.0, 0.9, 1.0, 1.0])
    phi = step_features(1, 0.0, 0, False)
    np.testing.assert_allclose(phi, [0.0, 1.0, 0.0, 0.0, 0.0])


def test_expert_reward_caps_overlap_at_600():
    assert expert_reward(600, 0.0, False) == pytest.approx(0.0)
    assert expert_reward(1200, 0.0, False) == pytest.approx(0.0)
    assert expert_reward(0, 0.0, False) == pytest.approx(-10.0)
    assert expert_reward(300, 20.0, True) == pytest.approx(-10 + 5 - 2 - 10)


@pytest.mark.parametrize("args", [(1, 3.0, 250, False), (-1, -12.5, 610, True), (1, 27.0, 0, True)])
def test_expert_reward_is_affine_in_features(args):
    assert expert_reward_from_features(step_features(*args)) == pytest.approx(expert_reward(*args[2:0:-1], args[3]))


@pytest.mark.parametrize(
    "args, match",
    [((0, 1.0, 5, False), "direction"), ((1, float("nan"), 5, False), "non-finite"), ((1, 1.0, -3, False), "negative")],
)
def test_step_features_reject_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        step_features(*args)
