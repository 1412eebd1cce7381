"""Every warning class wingwatch defines derives from WingwatchWarning, so that one filter reaches them all."""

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
    assert {"wingwatch.scenario.BelowThresholdWarning", "wingwatch.estimator.UnstableEstimatorWarning",
            "wingwatch.health.PartialAccommodationWarning", "wingwatch.errors.WingwatchWarning"} <= set(WARNING_CLASSES)


@pytest.mark.parametrize("name", sorted(WARNING_CLASSES))
def test_every_warning_class_derives_from_wingwatch_warning(name):
    assert issubclass(WARNING_CLASSES[name], WingwatchWarning), f"{name} does not derive from WingwatchWarning"
    assert issubclass(WARNING_CLASSES[name], UserWarning)  # the parent they had: filters on UserWarning still apply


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
