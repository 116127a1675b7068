"""Each node declares its parameters from one table: the shipped YAML names only declared ones,
within their ranges, and the docs' parameter tables are rendered from the same tables."""
import importlib

import pytest
import yaml

from ehafdi_common.parameter_table import ParameterValueError, marked_nodes
from ehafdi_tools.parameter_docs import NODE_TABLES, node_table, rendered
from helpers.paths import REPO

NODES = {"simulator_node": "ehafdi_sim.nodes.simulator_node",
         "feature_node": "ehafdi_monitor.nodes.feature_node",
         "monitor_node": "ehafdi_monitor.nodes.monitor_node"}
PARAMETER_DOCS = REPO / "docs" / "parameters.md"


def _sections():
    config = yaml.safe_load((REPO / "ehafdi_bringup" / "config" / "eha_fdi.yaml").read_text())
    return {key.rsplit("/", 1)[-1]: value["ros__parameters"] for key, value in config.items()}


@pytest.mark.parametrize("node", sorted(NODES))
def test_yaml_names_declared_parameters_within_their_ranges(node):
    table = importlib.import_module(NODES[node]).PARAMETERS
    section = _sections()[node]
    assert set(section) <= set(table), f"{node}: undeclared {sorted(set(section) - set(table))}"
    for name, value in section.items():
        try:
            table[name].check(name, value)
        except ParameterValueError as error:
            pytest.fail(f"{node}: {error}")


def test_every_node_of_the_yaml_exists():
    assert set(_sections()) == set(NODES)


@pytest.mark.parametrize("node", sorted(NODES))
def test_the_node_declares_the_documented_table(node):
    assert importlib.import_module(NODES[node]).PARAMETERS is node_table(node)


def test_the_docs_tables_are_the_nodes_tables():
    text = PARAMETER_DOCS.read_text()
    assert set(marked_nodes(text)) == set(NODE_TABLES)
    assert rendered(text) == text, ("docs/parameters.md differs from the nodes' tables: "
                                    "run python -m ehafdi_tools.parameter_docs docs/parameters.md")


NODE_CLASSES = {"simulator_node": "SimulatorNode", "feature_node": "FeatureNode", "monitor_node": "MonitorNode"}


@pytest.mark.parametrize("node", sorted(NODES))
def test_an_integer_set_live_for_a_float_parameter_is_taken_as_the_float(node, ros_context, tmp_path, monkeypatch):
    """`ros2 param set NODE NAME 2` for a float parameter: the node's pre-set hook takes it as 2.0,
    and a node's own request counters leave the request as it is (rclpy sets what every pre-set
    callback returns, joined)."""
    from rclpy.parameter import Parameter

    monkeypatch.setenv("ROS_HOME", str(tmp_path))
    table = importlib.import_module(NODES[node]).PARAMETERS
    live = [name for name, spec in table.items() if spec.kind is float and not spec.read_only and not spec.choices
            and float(spec.default).is_integer() and spec.low is not None and spec.low <= spec.default <= spec.high]
    assert live, node
    instance = getattr(importlib.import_module(NODES[node]), NODE_CLASSES[node])(context=ros_context)
    try:
        for name in live[:3]:
            value = int(table[name].default)
            results = instance.set_parameters([Parameter(name, value=value)])
            assert [r.successful for r in results] == [True], (name, [r.reason for r in results])
            got = instance.get_parameter(name).value
            assert isinstance(got, float) and got == value, name
    finally:
        instance.destroy_node()
