"""The shipped parameter files list every declared parameter with a valid value."""

from __future__ import annotations

import pytest

from dgn_ros.nodes import perception_node, sim_node
from dgn_ros.nodes.parameters import ParameterFileError, check_values, parameters_in_file
from dgn_ros.paths import config_dir


@pytest.mark.parametrize("module,name", [(sim_node, "sim_node"),
                                         (perception_node, "perception_node")])
def test_parameter_file_matches_declarations(module, name):
    values = parameters_in_file(config_dir() / f"{name}.yaml", name)
    check_values(values, module.PARAMETERS, name)
    assert set(values) == {s.name for s in module.PARAMETERS}
    assert values == {s.name: s.default for s in module.PARAMETERS}
    with pytest.raises(ParameterFileError, match="reliability"):
        check_values({"reliability": "sometimes"}, module.PARAMETERS, name)


def test_stamp_buffer_pairs_within_tolerance():
    buf = perception_node.StampBuffer(3)
    for s in (10, 20, 30, 40):
        buf.add(s, s)
    assert list(buf.items) == [20, 30, 40]  # oldest evicted
    assert buf.nearest(30, 0) == (30, 30)
    assert buf.nearest(33, 0) is None and buf.nearest(33, 5) == (30, 30)
    buf.drop_through(30)
    assert list(buf.items) == [40]


def test_depth_millimetres_mark_invalid_as_zero():
    import numpy as np

    mm = sim_node.depth_to_millimetres(np.array([[0.0, 1.25, np.nan, np.inf, 100.0]],
                                                np.float32))
    assert mm.dtype == np.uint16 and mm.tolist() == [[0, 1250, 0, 0, 65535]]
