"""Every warning class wingwatch defines derives from WingwatchWarning, so that one filter reaches them all;
every warning names the user's line that led to it, not the library's."""

import ast
import importlib
import inspect
import pkgutil
import warnings

import pytest

import wingwatch
from wingwatch.errors import WingwatchWarning


def _warning_classes() -> dict[str, type]:
    """The Warning subclasses defined in any module of the package (found by walking it, not listed by hand)."""
    found = {}
    for info in pkgutil.walk_packages(wingwatch.__path__, "wingwatch."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, Warning) and obj.__module__ == module.__name__:
                found[f"{module.__name__}.{name}"] = obj
    return found


WARNING_CLASSES = _warning_classes()


def test_the_walk_finds_the_warning_classes_of_several_modules():
    assert {"wingwatch.health.BelowThresholdWarning", "wingwatch.estimator.UnstableEstimatorWarning",
            "wingwatch.health.PartialAccommodationWarning", "wingwatch.errors.WingwatchWarning"} <= set(WARNING_CLASSES)


@pytest.mark.parametrize("name", sorted(WARNING_CLASSES))
def test_every_warning_class_derives_from_wingwatch_warning(name):
    assert issubclass(WARNING_CLASSES[name], WingwatchWarning), f"{name} does not derive from WingwatchWarning"
    assert issubclass(WARNING_CLASSES[name], UserWarning)  # the parent they had: filters on UserWarning still apply


def test_every_warning_class_is_importable_from_the_top_level_package_by_its_name():
    """The walk above, not the package's own list, says which classes there are: one defined in a new module is
    missed by ``wingwatch._WARNINGS`` and fails here."""
    by_name = {qualified.rsplit(".", 1)[1]: cls for qualified, cls in WARNING_CLASSES.items()}
    assert len(by_name) == len(WARNING_CLASSES), "two warning classes share a name: the top level holds one"
    missing = sorted(name for name, cls in by_name.items() if getattr(wingwatch, name, None) is not cls)
    assert not missing, f"not importable as wingwatch.<name>: {', '.join(missing)}"
    assert set(by_name) <= set(wingwatch.__all__) and set(by_name) <= set(dir(wingwatch))
    from wingwatch import CoarseRecordWarning, CutOffAtStartWarning  # the form docs/scenarios.md gives

    assert (CoarseRecordWarning.__module__, CutOffAtStartWarning.__module__) == ("wingwatch.timing",
                                                                                 "wingwatch.topology")


def test_the_classes_keep_their_wingwatch_parents_so_that_existing_filters_still_apply():
    from wingwatch.health import PartialAccommodationWarning
    from wingwatch.scenario import IneffectiveAccommodationWarning, UnusedSettingWarning, UnusedTableWarning

    assert issubclass(IneffectiveAccommodationWarning, PartialAccommodationWarning)
    assert issubclass(UnusedTableWarning, UnusedSettingWarning)


def test_one_filter_on_the_base_class_reaches_a_scenario_s_advice():
    from wingwatch.scenario import builtin_scenario_path, parse_scenario

    import tomllib

    data = tomllib.loads(builtin_scenario_path("paper_wind").read_text())
    data["simulation"]["duration"] = 2.0  # every fault onset after the end: a ShortRunWarning
    with warnings.catch_warnings():
        warnings.simplefilter("error", WingwatchWarning)
        with pytest.raises(WingwatchWarning, match="at or after the end of the run"):
            parse_scenario(data).build()
    assert wingwatch.WingwatchWarning is WingwatchWarning


def _warn_calls() -> list[tuple[str, int, ast.Call]]:
    """Every ``warnings.warn(...)`` call in the package's source: (file, line, call)."""
    root = importlib.import_module("wingwatch").__path__[0]
    found = []
    for path in sorted(__import__("pathlib").Path(root).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and ast.unparse(node.func) == "warnings.warn":
                found.append((path.name, node.lineno, node))
    return found


def test_every_warning_of_the_package_is_attributed_to_the_caller_outside_it():
    calls = _warn_calls()
    assert len(calls) >= 20  # the scan sees the package's warnings
    wrong = [f"{name}:{line}" for name, line, call in calls
             if not any(k.arg == "stacklevel" and ast.unparse(k.value) == "caller_stacklevel()" for k in call.keywords)]
    assert not wrong, f"warnings.warn without stacklevel=caller_stacklevel(): {', '.join(wrong)}"


def _build_paper_wind(duration: float):
    from wingwatch.scenario import builtin_scenario_path, parse_scenario

    import tomllib

    data = tomllib.loads(builtin_scenario_path("paper_wind").read_text())
    data["simulation"]["duration"] = duration
    return parse_scenario(data).build()  # the line a warning of the build must name


def test_a_scenario_s_advice_names_the_user_s_line_not_the_library_s():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _build_paper_wind(2.0)  # a ShortRunWarning, raised three calls deep in wingwatch.scenario
    short = [w for w in caught if "at or after the end of the run" in str(w.message)]
    assert short and all(w.filename == __file__ for w in caught), [(w.filename, w.lineno) for w in caught]
    lines, first = inspect.getsourcelines(_build_paper_wind)
    assert short[0].lineno == first + next(k for k, line in enumerate(lines) if "return parse_scenario" in line)


def test_a_campaign_s_renamed_key_warning_names_the_user_s_line():
    from wingwatch.campaign import parse_campaign
    from wingwatch.campaign.plan import plan_campaign
    from wingwatch.scenario import RenamedKeyWarning

    data = {"name": "rates", "scenario": "paper_no_wind", "runs": 1,
            "sweep": [{"path": "faults[2].rate", "name": "rate", "values": [0.1]}]}
    with pytest.warns(RenamedKeyWarning) as caught:
        plan_campaign(parse_campaign(data))
    assert {w.filename for w in caught} == {__file__}


def test_the_level_skips_every_frame_of_the_package():
    """Code compiled as if it were a module of the package, two functions deep, calling caller_stacklevel:
    the level names this test's line (3: the inner function, the outer one, then this frame)."""
    import os

    from wingwatch.errors import caller_stacklevel

    inside = os.path.join(os.path.dirname(wingwatch.__file__), "made_up_module.py")
    namespace = {"caller_stacklevel": caller_stacklevel}
    exec(compile("def inner():\n    return caller_stacklevel()\ndef outer():\n    return inner()\n", inside, "exec"),
         namespace)
    assert namespace["outer"]() == 3
    assert caller_stacklevel() == 1  # called from outside the package: the caller's own line


def _build_in_python():
    from wingwatch.actuators import ActuatorFailure
    from wingwatch.presets import paper_estimator
    from wingwatch.signals import DisturbanceModel, FaultSchedule
    from wingwatch.simulate import Simulation
    from wingwatch.topology import Topology

    return Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1), DisturbanceModel(1),
                      actuator_failures={1: [ActuatorFailure("lock_in_place", onset=1.0)]}, duration=2.0)


def test_a_simulation_s_build_warning_names_the_user_s_line_not_the_generated_init():
    """Simulation.__post_init__ is called by the __init__ dataclasses compiles from "<string>": the warning named
    "<string>:24", not the user's Simulation(...) line."""
    from wingwatch.actuators import IdleActuatorFailureWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _build_in_python()
    idle = [w for w in caught if w.category is IdleActuatorFailureWarning]
    lines, first = inspect.getsourcelines(_build_in_python)
    assert [(w.filename, w.lineno) for w in idle] == [
        (__file__, first + next(k for k, line in enumerate(lines) if "return Simulation(" in line))]
