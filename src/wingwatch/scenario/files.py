"""Scenario files: the ones shipped with wingwatch, and reading one (a path or a built-in name).

Apart from :func:`~wingwatch.scenario.build.parse_scenario`, which validates
what a file holds, as this is the one place that touches the file system:
its errors name the file (``studies/typo.toml: invalid scenario: ...``).
"""

from __future__ import annotations

from pathlib import Path

from wingwatch.scenario.build import Scenario, parse_scenario
from wingwatch.tomlfiles import file_label, naming_file, packaged_file, packaged_names, read_toml

__all__ = ["BUILTIN_SCENARIOS", "builtin_scenario_path", "load_scenario"]


#: Scenario files shipped with the package (``wingwatch run NAME`` accepts these names).
BUILTIN_SCENARIOS = packaged_names("scenarios")


def builtin_scenario_path(name: str) -> Path:
    """Path of a scenario shipped with wingwatch (``paper_no_wind``, ``paper_wind``, ...)."""
    return packaged_file("scenarios", name, "scenario")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (or a built-in name).

    Its errors start with the file's path as given (``studies/typo.toml:
    invalid scenario: ...``), or ``built-in scenario NAME``; the scenario
    keeps that label (``source_file``) for the errors of building it
    (``wingwatch check`` and ``run`` name the file for those too).
    """
    data, text, resolved = read_toml(path, "scenario", BUILTIN_SCENARIOS, builtin_scenario_path)
    label = file_label(path, "scenario", BUILTIN_SCENARIOS)
    with naming_file(label):
        scenario = parse_scenario(data, source_text=text, source_dir=str(resolved.parent))
    return scenario.model_copy(update={"source_file": label})
