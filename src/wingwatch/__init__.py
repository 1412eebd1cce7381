"""wingwatch: fault estimation and health monitoring for leader-follower UAV formations."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("wingwatch")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from wingwatch._lazy import lazy_attributes  # noqa: E402
from wingwatch.errors import (  # noqa: E402
    DesignError, ModelError, ScenarioError, SimulationError, TopologyError, WingwatchError, WingwatchWarning,
)

#: Names of the top-level API imported from their modules at first use (PEP 562), so that ``import
#: wingwatch`` (every subprocess drawing figures, for one) does not import scipy and numba.
_LAZY = {"ErrorSystem": "wingwatch.estimator", "EstimatorGains": "wingwatch.estimator",
         "IntermediateEstimator": "wingwatch.estimator", "LinearModel": "wingwatch.model",
         "Topology": "wingwatch.topology"}

__getattr__ = lazy_attributes(__name__, _LAZY)

__all__ = [
    "DesignError", "ErrorSystem", "EstimatorGains", "IntermediateEstimator", "LinearModel",
    "ModelError", "ScenarioError", "SimulationError", "Topology", "TopologyError", "WingwatchError",
    "WingwatchWarning", "__version__",
]
