"""wingwatch: fault estimation and health monitoring for leader-follower UAV formations."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("wingwatch")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from wingwatch._lazy import lazy_attributes, lazy_dir  # noqa: E402
from wingwatch.errors import (  # noqa: E402
    ConfigurationError, DesignError, ModelError, ScenarioError, SimulationError, TopologyError, WingwatchError,
    WingwatchWarning,
)

#: Names of the top-level API imported from their modules at first use (PEP 562), so that ``import
#: wingwatch`` (every subprocess drawing figures, for one) does not import scipy and numba: the model and graph,
#: the estimator and its design, what a simulation is given and the simulation, scenario files and results.
_LAZY = {
    "LinearModel": "wingwatch.model", "Topology": "wingwatch.topology",
    "ErrorSystem": "wingwatch.estimator", "EstimatorGains": "wingwatch.estimator",
    "IntermediateEstimator": "wingwatch.estimator",
    "DesignOptions": "wingwatch.design", "synthesize_gains": "wingwatch.design",
    "paper_estimator": "wingwatch.presets", "paper_gains": "wingwatch.presets", "paper_model": "wingwatch.presets",
    "FaultSchedule": "wingwatch.signals", "Step": "wingwatch.signals", "Ramp": "wingwatch.signals",
    "Exponential": "wingwatch.signals", "Sinusoid": "wingwatch.signals", "DisturbanceModel": "wingwatch.signals",
    "CommunicationFailure": "wingwatch.comms", "Simulation": "wingwatch.simulate",
    "Scenario": "wingwatch.scenario", "load_scenario": "wingwatch.scenario",
    "load_results": "wingwatch.results", "fault_estimation_metrics": "wingwatch.metrics",
}

#: Every warning class of the package, by the module defining it: ``from wingwatch import CoarseRecordWarning``
#: finds the one a message names without knowing where it is raised (all derive from WingwatchWarning).
_WARNINGS = {
    "wingwatch.actuators": ["IdleActuatorFailureWarning"],
    "wingwatch.campaign.plan": ["FailingPointWarning", "IneffectiveSweepWarning", "RepeatedDrawWarning"],
    "wingwatch.design.errors": ["MuScaleWarning", "PinnedDesignWarning"],
    "wingwatch.errors": ["UnusedSettingWarning"],
    "wingwatch.estimator": ["DegenerateGainWarning", "PerModeNormWarning", "UnstableEstimatorWarning"],
    "wingwatch.flight.config": ["TurnSpeedWarning"],
    "wingwatch.flight.source": ["CollisionGeometryWarning", "StillAirCheckWarning"],
    "wingwatch.health": ["BelowThresholdWarning", "PartialAccommodationWarning", "RecomputedThresholdWarning",
                         "StaleThresholdWarning"],
    "wingwatch.plots.jobs": ["FiguresLeftOutWarning"],
    "wingwatch.reconfigure": ["CutOffByDepartureWarning", "CutOffByRadioFailureWarning", "JoinedByRewiringWarning"],
    "wingwatch.roundoff": ["RoundOffWarning"],
    "wingwatch.scenario.warning_classes": ["IneffectiveAccommodationWarning", "PaperGainsOnOtherModelWarning",
                                           "PaperGainsWithOtherWeightsWarning", "RenamedKeyWarning",
                                           "UnflownFaultAccommodationWarning", "UnusedTableWarning"],
    "wingwatch.supervision": ["AdaptedSupervisorWarning"],
    "wingwatch.timing": ["AliasedSignalWarning", "CoarseRecordWarning", "SamplePeriodWarning", "ShortRunWarning"],
    "wingwatch.topology": ["CutOffAtStartWarning", "CutOffWarning", "NodeLabelWarning"],
}
_LAZY.update({name: module for module, names in _WARNINGS.items() for name in names})

__all__ = ["ConfigurationError", "DesignError", "ModelError", "ScenarioError", "SimulationError", "TopologyError",
           "WingwatchError", "WingwatchWarning", "__version__"]
__all__ += sorted(_LAZY)

__getattr__ = lazy_attributes(__name__, _LAZY)
__dir__ = lazy_dir(globals(), __all__)
