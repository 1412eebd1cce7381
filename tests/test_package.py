"""The top-level namespace: the main API objects are there, listed, and imported at first use only; the modules
depend on one another in one direction."""

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest

import wingwatch

#: Where each object a user reaches for first is defined, written out here independently of wingwatch._LAZY.
MAIN_API = {
    "LinearModel": "wingwatch.model", "Topology": "wingwatch.topology", "ErrorSystem": "wingwatch.estimator",
    "EstimatorGains": "wingwatch.estimator", "IntermediateEstimator": "wingwatch.estimator",
    "DesignOptions": "wingwatch.design.options", "synthesize_gains": "wingwatch.design.synthesis",
    "paper_model": "wingwatch.presets", "paper_gains": "wingwatch.presets", "paper_estimator": "wingwatch.presets",
    "FaultSchedule": "wingwatch.signals", "Step": "wingwatch.signals", "Ramp": "wingwatch.signals",
    "Exponential": "wingwatch.signals", "Sinusoid": "wingwatch.signals", "DisturbanceModel": "wingwatch.signals",
    "CommunicationFailure": "wingwatch.comms", "Simulation": "wingwatch.simulate",
    "Scenario": "wingwatch.scenario.build", "load_scenario": "wingwatch.scenario.files",
    "load_results": "wingwatch.results", "fault_estimation_metrics": "wingwatch.metrics",
}


@pytest.mark.parametrize("name, home", sorted(MAIN_API.items()))
def test_a_main_api_object_is_at_the_top_level_and_listed(name, home):
    obj = getattr(wingwatch, name)
    assert obj is getattr(importlib.import_module(obj.__module__), name) and obj.__module__ == home
    assert name in dir(wingwatch) and name in wingwatch.__all__


def test_dir_lists_the_public_api_and_the_submodules_imported_not_the_package_s_helpers():
    import wingwatch.flight
    import wingwatch.scenario  # noqa: F401  (a submodule, an attribute of the package once imported)

    listed = dir(wingwatch)
    assert set(MAIN_API) <= set(listed) and {"ScenarioError", "__version__", "scenario", "flight"} <= set(listed)
    assert not {"PackageNotFoundError", "version", "_LAZY", "_lazy", "lazy_attributes", "lazy_dir"} & set(listed)
    submodules = {name for name in listed if f"wingwatch.{name}" in sys.modules}
    assert set(listed) - submodules == set(wingwatch.__all__) and listed == sorted(listed)
    flight = {name for name in dir(wingwatch.flight) if f"wingwatch.flight.{name}" not in sys.modules}
    assert flight == set(wingwatch.flight.__all__)


def test_an_unknown_name_is_an_attribute_error_naming_it():
    with pytest.raises(AttributeError, match=r"^module 'wingwatch' has no attribute 'Simulations'$"):
        wingwatch.Simulations


def test_importing_wingwatch_imports_none_of_the_simulation_stack_until_a_name_is_used():
    code = ("import sys, wingwatch\n"
            "heavy = [m for m in ('numba', 'scipy', 'networkx', 'xarray', 'wingwatch.simulate') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "assert 'Simulation' in dir(wingwatch) and 'wingwatch.simulate' not in sys.modules\n"
            "wingwatch.Simulation\n"
            "assert 'wingwatch.simulate' in sys.modules\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


#: Imports that run against the modules' direction, each with why: a section's factory of the runtime object it
#: describes (the runtime module reads the section at its top, the section imports it when asked to build).
UPWARD_IMPORTS = {("wingwatch.flight.config", "wingwatch.flight.source"): "FlightConfig.build"}


def _imported_modules(tree: ast.Module, modules: set[str]) -> set[str]:
    """The modules of ``modules`` that ``tree`` imports, at its top or in a function; not those imported for type
    checking only (``if TYPE_CHECKING:``), which do not run."""
    found = set()

    class Imports(ast.NodeVisitor):
        def visit_If(self, node: ast.If) -> None:
            type_checking = isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
            for child in (node.orelse if type_checking else [node.test, *node.body, *node.orelse]):
                self.visit(child)

        def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
            assert node.level == 0, "wingwatch imports absolutely"
            found.update({node.module, *(f"{node.module}.{alias.name}" for alias in node.names)} & modules)

        def visit_Import(self, node: ast.Import) -> None:
            found.update({alias.name for alias in node.names} & modules)

    Imports().visit(tree)
    return found


def test_the_modules_depend_on_one_another_in_one_direction():
    """The graph of wingwatch's imports (package __init__ files included) has no cycle once the listed upward
    imports are left out, and each listed one is still there (else the list is stale)."""
    root = Path(wingwatch.__file__).parent
    paths = {".".join(p.relative_to(root.parent).with_suffix("").parts).removesuffix(".__init__"): p
             for p in root.rglob("*.py")}
    graph = nx.DiGraph()
    for module, path in paths.items():
        graph.add_node(module)
        targets = _imported_modules(ast.parse(path.read_text(encoding="utf-8")), set(paths)) - {module}
        graph.add_edges_from((module, target) for target in targets)
    assert graph.number_of_nodes() > 50 and graph.number_of_edges() > 300  # the walk found the imports
    assert set(UPWARD_IMPORTS) <= set(graph.edges)
    graph.remove_edges_from(UPWARD_IMPORTS)
    assert nx.is_directed_acyclic_graph(graph), f"import cycles: {list(nx.simple_cycles(graph))[:5]}"
