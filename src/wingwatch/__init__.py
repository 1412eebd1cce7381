"""wingwatch: fault estimation and health monitoring for leader-follower UAV formations."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("wingwatch")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from wingwatch.errors import (  # noqa: E402
    DesignError, ModelError, ScenarioError, SimulationError, TopologyError, WingwatchError,
)
from wingwatch.estimator import ErrorSystem, EstimatorGains, IntermediateEstimator  # noqa: E402
from wingwatch.model import LinearModel  # noqa: E402
from wingwatch.topology import Topology  # noqa: E402

__all__ = [
    "DesignError", "ErrorSystem", "EstimatorGains", "IntermediateEstimator", "LinearModel",
    "ModelError", "ScenarioError", "SimulationError", "Topology", "TopologyError", "WingwatchError",
    "__version__",
]
