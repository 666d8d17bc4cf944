"""Map specifications: the texture-density knob, files of the user's own, and the built-in maps' checks."""

import json

import numpy as np
import pytest

from sb3_slamirl.envs import MapSpec, Wall, load_map_spec, make_map
from sb3_slamirl.envs.maps import MAP_NAMES


def test_texture_density_cuts_a_wall_into_posters_and_plain_stretches():
    wall = Wall((0.0, 0.0), (7.0, 0.0), "poster0", texture_density=0.25, texture_period=2.0, gap_texture="plain_grey")
    pieces = wall.pieces()
    textured = sum(s1 - s0 for s0, s1, t in pieces if t == "poster0")
    assert [t for _, _, t in pieces[:2]] == ["poster0", "plain_grey"]
    assert pieces[0][:2] == (0.0, 0.5) and pieces[-1][1] == pytest.approx(7.0)
    assert textured == pytest.approx(0.5 * 3 + 0.5)  # three whole periods and the start of a fourth
    assert Wall((0.0, 0.0), (3.0, 0.0), "poster0").pieces() == [(0.0, 3.0, "poster0")]
    assert Wall((0.0, 0.0), (3.0, 0.0), "poster0", texture_density=0.0).pieces() == [(0.0, 3.0, "plain_white")]


@pytest.mark.parametrize("kwargs", [{"texture_density": 1.5}, {"texture_density": -0.1}, {"texture_period": 0.0}])
def test_bad_wall_settings_name_the_value(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        Wall((0.0, 0.0), (1.0, 0.0), "poster0", **kwargs)


@pytest.mark.parametrize("name", ["map1", "map2", "map3", "map4"])
def test_built_in_maps_survive_a_json_round_trip(tmp_path, name):
    spec = make_map(name)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(spec.to_dict()))
    loaded = load_map_spec(path)
    assert loaded.walls == spec.walls and loaded.starts == spec.starts and loaded.goals == spec.goals
    assert np.array_equal(loaded.occupancy, spec.occupancy)


def test_a_python_map_file_defines_map_spec(tmp_path):
    path = tmp_path / "corridor.py"
    path.write_text(
        "from sb3_slamirl.envs import MapSpec, Wall\n"
        "walls = [Wall((0, 0), (8, 0), 'poster0', texture_density=0.5), Wall((8, 0), (8, 3), 'poster1'),\n"
        "         Wall((8, 3), (0, 3), 'poster2', texture_density=0.5), Wall((0, 3), (0, 0), 'brick0')]\n"
        "MAP_SPEC = MapSpec('corridor', walls, (0, 8, 0, 3), 'checker0',\n"
        "                   starts={'S': (1, 1.5, 0)}, goals={'G': (6, 1.5)})\n"
    )
    spec = load_map_spec(path)
    assert spec.name == "corridor" and spec.walls[0].texture_density == 0.5


def test_bad_map_sources_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown map 'map9'"):
        load_map_spec("map9")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_map_spec(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_map_spec(bad)
    data = make_map("map1").to_dict()
    bad.write_text(json.dumps({k: v for k, v in data.items() if k != "walls"}))
    with pytest.raises(ValueError, match="lacks \\['walls'\\]"):
        load_map_spec(bad)
    bad.write_text(json.dumps({**data, "walls": [{**data["walls"][0], "texture": "velvet"}]}))
    with pytest.raises(ValueError, match="unknown textures \\['velvet'\\]"):
        load_map_spec(bad)
    bad.write_text(json.dumps({**data, "goals": {"G": [-5.0, 1.0]}}))
    with pytest.raises(ValueError, match="goal 'G'"):
        load_map_spec(bad)
    no_spec = tmp_path / "empty.py"
    no_spec.write_text("x = 1\n")
    with pytest.raises(ValueError, match="must define MAP_SPEC"):
        load_map_spec(no_spec)


def test_every_built_in_map_passes_its_own_check():
    for name in MAP_NAMES:
        spec = make_map(name, seed=3)
        assert isinstance(spec, MapSpec)
        spec.check()
