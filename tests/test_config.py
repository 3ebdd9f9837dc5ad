from pathlib import Path

import pytest

from tsotan_dist.config import ConfigError, TsotanParams, load_config, spec_from_dict

CONFIGS = sorted((Path(__file__).parent.parent / "configs").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_load(path):
    spec = load_config(path)
    assert spec.robots.size >= 1


def test_contract_keys_are_read():
    spec = spec_from_dict({
        "map": {"generator": "random", "width": 50, "height": 40, "obstacle_density": 0.2, "seed": 3},
        "robots": {"count": 6, "radius": 0.3, "speed": 1},
        "tasks": {"initial": 10, "queued": 5, "probability": 0.25},
        "mission": {"name": "m1", "tick_s": 0.0},
        "tsotan": {"method": "complete", "gamma": 1.5, "mu": 1.05, "execution_horizon": 5,
                   "planning_window": 10, "time_limit_s": 600},
    })
    assert (spec.map.width, spec.map.height, spec.map.seed) == (50, 40, 3)
    assert spec.tsotan.method == "complete" and spec.tsotan.mu == 1.05
    assert spec.mission.name == "m1"


def test_explicit_lists_are_read():
    spec = spec_from_dict({
        "robots": {"list": [{"id": "a", "start": [1, 1]}, {"id": "b"}]},
        "tasks": {"list": [{"cell": [4, 7], "release": 12}]},
    })
    assert [r.id for r in spec.robots.list] == ["a", "b"]
    assert spec.robots.list[0].start == (1, 1)
    assert spec.tasks.list[0].cell == (4, 7) and spec.tasks.list[0].release == 12


@pytest.mark.parametrize("data, words", [
    ({"map": {"genertor": "office"}}, "unknown key(s): genertor"),
    ({"mapp": {}}, "unknown table(s): mapp"),
    ({"map": {"generator": "maze"}}, "map.generator"),
    ({"robots": {"count": 0}}, "robots.count"),
    ({"robots": {"radius": -1}}, "robots.radius"),
    ({"robots": {"speed": 1.5}}, "robots.speed"),
    ({"tasks": {"probability": 0}}, "tasks.probability"),
    ({"tsotan": {"gamma": 0.5}}, "tsotan.gamma"),
    ({"tsotan": {"method": "magic"}}, "tsotan.method"),
    ({"tsotan": {"field_cache_mib": 0}}, "tsotan.field_cache_mib"),
    ({"tsotan": {"field_cache_mib": "big"}}, "tsotan.field_cache_mib"),
    ({"tsotan": {"prefetch_fields": "yes"}}, "tsotan.prefetch_fields"),
    ({"tsotan": {"prefetch_fields": 1}}, "tsotan.prefetch_fields"),
    ({"tsotan": {"execution_horizon": 11, "planning_window": 10}}, "planning_window"),
    ({"tasks": {"list": [{"cell": [1]}]}}, "cell"),
    ({"robots": {"list": [{"id": "a"}, {"id": "a"}]}}, "duplicate"),
])
def test_bad_configs_name_the_key(data, words):
    with pytest.raises(ConfigError, match=None) as error:
        spec_from_dict(data)
    assert words in str(error.value)


def test_relative_map_file_is_read_relative_to_the_config(tmp_path):
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "tiny.map").write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.@.\n")
    (tmp_path / "m.toml").write_text('[map]\nfile = "maps/tiny.map"\n[robots]\ncount = 1\n')
    spec = load_config(tmp_path / "m.toml")
    assert spec.map_path() == tmp_path / "maps" / "tiny.map"


def test_invalid_toml_is_one_clear_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[map\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(path)


@pytest.mark.parametrize("setting, tick_s, expected", [
    ("auto", 0.0, False), ("auto", 0.2, True), (True, 0.0, True), (False, 0.5, False)])
def test_agents_prefetch_fields_by_default_only_on_a_wall_clock(setting, tick_s, expected):
    assert TsotanParams(prefetch_fields=setting).prefetches(tick_s) is expected


def test_the_execution_table_validates_itself_and_defaults_to_the_perfect_driver():
    assert spec_from_dict({}).execution.driver == "perfect"
    execution = spec_from_dict({"execution": {"driver": "delayed", "delay_probability": 0.05,
                                              "delay_ticks": [1, 5], "delay_model": "poisson"}}).execution
    assert execution.delay_ticks == (1, 5) and execution.dependency_graph and execution.seed is None
    for bad, words in (({"driver": "fast"}, "execution.driver"), ({"delay_probability": 1.5}, "delay_probability"),
                       ({"delay_ticks": [3, 1]}, "delay_ticks"), ({"delay_ticks": [0, 2]}, "delay_ticks"),
                       ({"delay_model": "gauss"}, "delay_model"), ({"dependency_graph": 1}, "dependency_graph"),
                       ({"seed": "x"}, "execution.seed"), ({"delay": 1}, "unknown key")):
        with pytest.raises(ConfigError, match=words):
            spec_from_dict({"execution": bad})


def test_the_delays_seed_defaults_to_the_mission_s():
    from tsotan_dist.mission import build_mission
    assert build_mission(spec_from_dict({"seed": 7}), None).execution.seed == 7
    assert build_mission(spec_from_dict({"seed": 7, "execution": {"seed": 2}}), 9).execution.seed == 2
