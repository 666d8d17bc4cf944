"""The package's imports, read with ``ast``: no cycles, and none against the data flow."""

from pathlib import Path

from sb3_slamirl.architecture import cycles, import_graph, layer_of, upward_imports

REPO = Path(__file__).resolve().parent.parent


def test_every_module_has_a_layer_and_the_graph_sees_real_imports():
    graph = import_graph(REPO)
    for module in graph:
        layer_of(module)  # raises for a module no layer holds
    assert "sb3_slamirl.artifacts" in graph["sb3_slamirl.expert"]
    assert "sb3_slamirl.envs.active_slam" in graph["sb3_slamirl.envs"]


def test_no_import_cycles():
    assert cycles(import_graph(REPO)) == []


def test_no_import_against_the_data_flow():
    assert upward_imports(import_graph(REPO)) == []


def test_the_checks_catch_a_cycle_and_an_upward_import():
    graph = {"sb3_slamirl.io": {"sb3_slamirl.report"}, "sb3_slamirl.report": {"sb3_slamirl.io"}}
    assert cycles(graph) == [["sb3_slamirl.io", "sb3_slamirl.report"]]
    assert upward_imports(graph) == [("sb3_slamirl.io", "sb3_slamirl.report")]
