import pytest

from dgn_ros.sim.config import SimConfigError, config_from_dict, load_config, with_overrides


def test_shipped_config_loads():
    cfg = load_config()
    assert cfg.simulator.hfov_deg == 90.0 and cfg.episodes.max_steps == 500
    assert cfg.digest() == load_config().digest()


@pytest.mark.parametrize("data, message", [
    ({"simulator": {"widht": 3}}, "simulator.widht: unknown key"),
    ({"simulator": {"width": "wide"}}, "simulator.width: expected an integer"),
    ({"simulator": {"width": 8}}, "simulator.width: must be >= 16"),
    ({"simulator": {"hfov_deg": 200}}, "simulator.hfov_deg: must be in"),
    ({"episodes": {"max_steps": 1.5}}, "episodes.max_steps: expected an integer"),
    ({"perception": {"miss_rate": 2}}, "perception.miss_rate: must be in"),
    ({"evaluation": {"perception": "magic"}}, "evaluation.perception"),
    ({"bogus": {}}, "sim.bogus: unknown section"),
])
def test_bad_config_names_the_key(data, message):
    with pytest.raises(SimConfigError) as info:
        config_from_dict(data)
    assert message in str(info.value)


def test_overrides_are_validated():
    cfg = config_from_dict({})
    assert with_overrides(cfg, "evaluation", workers=3).evaluation.workers == 3
    with pytest.raises(SimConfigError, match="workers"):
        with_overrides(cfg, "evaluation", workers=0)


def test_missing_file(tmp_path):
    with pytest.raises(SimConfigError, match="x.yaml: config file does not exist"):
        load_config(tmp_path / "x.yaml")


def test_the_harness_and_the_nodes_detect_from_the_same_mask_size():
    """perception_node's ground_truth backend and the harness's ground-truth perception must
    drop the same small instances, or a result measured in-process is not the nodes' result."""
    from dgn_ros.perception.config import PerceptionConfig as NodePerception
    from dgn_ros.perception.config import load_perception_config
    from dgn_ros.sim.config import PerceptionConfig as SimPerception

    shipped = load_config().perception.min_pixels
    assert load_perception_config().detector.min_mask_pixels == shipped
    assert NodePerception().detector.min_mask_pixels == SimPerception().min_pixels == shipped
