"""The top-level namespace: the main API objects are there, listed, and imported at first use only."""

import importlib
import subprocess
import sys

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
    "CommunicationFailure": "wingwatch.comms", "Simulation": "wingwatch.simulate", "Scenario": "wingwatch.scenario",
    "load_scenario": "wingwatch.scenario", "load_results": "wingwatch.results",
    "fault_estimation_metrics": "wingwatch.metrics",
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
