import pytest

from dgn_ros.core.config import ConfigError, DGNConfig, load_config


def test_shipped_config_equals_defaults(cfg):
    assert cfg == DGNConfig()


def test_overrides_nested_and_dotted(tmp_path):
    c = load_config(overrides={"decision": {"tau": 0.2}, "planning.robot_radius_m": 0.35})
    assert c.decision.tau == 0.2 and c.planning.robot_radius_m == 0.35


@pytest.mark.parametrize("text, key", [
    ("ikg:\n  robot_sise_m: 0.4\n", "ikg.robot_sise_m"),
    ("decision:\n  tau: high\n", "decision.tau"),
    ("decision:\n  tau: 1.5\n", "decision.tau"),
    ("grid:\n  pixel_stride: 2.5\n", "grid.pixel_stride"),
    ("decision:\n  rule: greedy\n", "decision.rule"),
    ("navigator:\n  use_ekg: 1\n", "navigator.use_ekg"),
    ("bogus: {}\n", "bogus"),
    ("ikg: 3\n", "ikg"),
])
def test_bad_values_name_the_key(tmp_path, text, key):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert key in str(err.value) and str(p) in str(err.value)


def test_cross_check_heights(tmp_path):
    p = tmp_path / "h.yaml"
    p.write_text("grid:\n  obstacle_min_height_m: 1.0\n  obstacle_max_height_m: 0.5\n")
    with pytest.raises(ConfigError, match="obstacle_max_height_m"):
        load_config(p)


def test_damaged_yaml(tmp_path):
    p = tmp_path / "d.yaml"
    p.write_text("ikg: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(p)


def test_yaml_mapping_reader_errors(tmp_path):
    from dgn_ros.core.yaml_io import read_yaml_mapping

    class E(ValueError):
        pass

    with pytest.raises(E, match="a.yaml: thing file does not exist"):
        read_yaml_mapping(tmp_path / "a.yaml", E, "thing file")
    (tmp_path / "b.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(E, match="top level of the thing file must be a mapping, got list"):
        read_yaml_mapping(tmp_path / "b.yaml", E, "thing file")
    (tmp_path / "c.yaml").write_text("")
    assert read_yaml_mapping(tmp_path / "c.yaml", E, "thing file") == {}
    with pytest.raises(E, match="must be a mapping, got NoneType"):
        read_yaml_mapping(tmp_path / "c.yaml", E, "thing file", empty_ok=False)
    (tmp_path / "d.yaml").write_text("a: [1\n")
    with pytest.raises(E, match="d.yaml: not valid YAML"):
        read_yaml_mapping(tmp_path / "d.yaml", E, "thing file")
