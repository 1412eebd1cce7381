"""Scenario files: a TOML description of a study, validated with pydantic.

A scenario names the model, the graph, the estimator gains, the faults, the
disturbances, the control source and the time grid. Every section can be
switched off (``enabled = false``) without deleting it. :func:`load_scenario`
reads and validates a file; :meth:`Scenario.build` turns it into a runnable
:class:`~wingwatch.simulate.Simulation`. Validation errors are raised as
:class:`~wingwatch.errors.ScenarioError` with one line per problem, each
naming the field (``faults[1].onset: ...``), under ``invalid scenario:``;
so are the errors of a field found when the scenario is built
(:func:`field_error`).

The paper's two cases are shipped as ``scenarios/paper_no_wind.toml`` and
``scenarios/paper_wind.toml`` (Tables 1 and 2).

The modules, each importing only those before it:

- :mod:`~wingwatch.scenario.warning_classes`: the warnings of a scenario's own advice;
- :mod:`~wingwatch.scenario.tables`: the file's tables, each validated on its own;
- :mod:`~wingwatch.scenario.field_errors`: the ``invalid scenario:`` messages, one line per field;
- :mod:`~wingwatch.scenario.build`: the :class:`Scenario`, its tables checked together and built;
- :mod:`~wingwatch.scenario.files`: the shipped scenarios, and reading a file.

Their names are importable from here, as are the warnings of the modules a
scenario builds on that its advice raises (``ShortRunWarning``,
``UnusedSettingWarning``, ...).
"""

from wingwatch.errors import UnusedSettingWarning
from wingwatch.health import BelowThresholdWarning
from wingwatch.reconfigure import CutOffByDepartureWarning, CutOffByRadioFailureWarning, JoinedByRewiringWarning
from wingwatch.scenario.build import (CALIBRATION_FIRST_RUN, CAMPAIGN_BASE_KEY, DEFAULT_SUPERVISOR_PERIOD,
                                      PLACED_POLES_NEED_NO_REDESIGN, SCENARIO_TERMS, Scenario, parse_scenario)
from wingwatch.scenario.field_errors import (INVALID_SCENARIO, KIND_REQUIRED, TOP_LEVEL_HINT, field_error,
                                             invalid_scenario)
from wingwatch.scenario.files import BUILTIN_SCENARIOS, builtin_scenario_path, load_scenario
from wingwatch.scenario.tables import (CONDITIONAL_VARIABLES, DEFAULT_CALIBRATION_RUNS, DEFAULT_MEAN_DEGREE,
                                       DEFAULT_WINDOW, FAULT_KINDS, MODEL_LABEL_KEYS, RENAMED_FAULT_KEYS,
                                       TOPOLOGY_PRESETS, WEIGHT_DEFAULTS, ActuatorFailureEntry, AgentRef,
                                       CollisionSection, CommunicationFailureEntry, ControlSection, DamageSection,
                                       DisturbanceSection, EstimatorSection, ExponentialFault, FaultEntry,
                                       HealthSection, Matrix, ModelSection, Pole, RampFault,
                                       ReconfigurationSection, SimulationSection, SinusoidFault, StepFault,
                                       TopologySection, WindSection, off_the_time_grid, recordable_variables)
from wingwatch.scenario.warning_classes import (IneffectiveAccommodationWarning, PaperGainsOnOtherModelWarning,
                                                PaperGainsWithOtherWeightsWarning, RenamedKeyWarning,
                                                UnflownFaultAccommodationWarning, UnusedTableWarning)
from wingwatch.timing import AliasedSignalWarning, SamplePeriodWarning, ShortRunWarning

__all__ = ["Scenario", "load_scenario", "parse_scenario", "builtin_scenario_path", "BUILTIN_SCENARIOS",
           "BelowThresholdWarning", "UnusedSettingWarning", "UnusedTableWarning", "ShortRunWarning",
           "AliasedSignalWarning", "SamplePeriodWarning", "IneffectiveAccommodationWarning", "RenamedKeyWarning",
           "PaperGainsOnOtherModelWarning", "PaperGainsWithOtherWeightsWarning", "UnflownFaultAccommodationWarning",
           "recordable_variables", "CutOffByDepartureWarning", "CutOffByRadioFailureWarning",
           "JoinedByRewiringWarning",
           # the tables (and their defaults), the messages' parts and the building's constants
           "Matrix", "AgentRef", "SimulationSection", "CONDITIONAL_VARIABLES", "MODEL_LABEL_KEYS", "ModelSection",
           "DEFAULT_MEAN_DEGREE", "TOPOLOGY_PRESETS", "TopologySection", "WEIGHT_DEFAULTS", "Pole",
           "EstimatorSection", "StepFault", "ExponentialFault", "SinusoidFault", "RampFault", "FaultEntry",
           "FAULT_KINDS", "RENAMED_FAULT_KEYS", "ActuatorFailureEntry", "DamageSection", "WindSection",
           "DisturbanceSection", "CommunicationFailureEntry", "ReconfigurationSection", "DEFAULT_WINDOW",
           "DEFAULT_CALIBRATION_RUNS", "off_the_time_grid", "HealthSection", "CollisionSection", "ControlSection",
           "INVALID_SCENARIO", "invalid_scenario", "field_error", "TOP_LEVEL_HINT", "KIND_REQUIRED",
           "CALIBRATION_FIRST_RUN", "DEFAULT_SUPERVISOR_PERIOD", "PLACED_POLES_NEED_NO_REDESIGN", "SCENARIO_TERMS",
           "CAMPAIGN_BASE_KEY"]
