"""Certified LMI design and verification of the distributed intermediate estimator.

See docs/design.md for the conditions and a worked example.
"""

from wingwatch.design.checks import OutputReduction, check_detectable, check_graph, reduce_outputs
from wingwatch.design.compare import (
    DesignComparison, DesignSummary, StepMetrics, compare_designs, fault_step_response,
)
from wingwatch.design.errors import (
    InfeasibleDesignError, MuScaleWarning, PinnedDesignWarning, UndetectableModelError, UnobservableModelError,
    UnverifiedDesignError,
)
from wingwatch.design.files import (
    PINNED_NOT_SIMULATED, design_to_dict, load_design_certificate, load_design_file, placement_to_dict,
    write_design_file, write_placement_file,
)
from wingwatch.design.options import DesignOptions
from wingwatch.design.poles import check_observable, place_estimator_poles
from wingwatch.design.region import SpectrumRegion
from wingwatch.design.synthesis import DesignInfo, DesignResult, centralized_design, synthesize_gains
from wingwatch.design.verify import (
    Certificate, Verification, points_to_check, still_certified, verify_gains,
)
from wingwatch.errors import DesignError, TopologyError

__all__ = [
    "DesignComparison", "DesignSummary", "StepMetrics", "compare_designs", "fault_step_response",
    "PINNED_NOT_SIMULATED", "design_to_dict", "load_design_certificate", "load_design_file",
    "placement_to_dict", "write_design_file", "write_placement_file",
    "Certificate", "DesignError", "DesignInfo", "DesignOptions", "DesignResult",
    "InfeasibleDesignError", "MuScaleWarning", "OutputReduction", "PinnedDesignWarning", "SpectrumRegion",
    "TopologyError",
    "UndetectableModelError", "UnobservableModelError", "UnverifiedDesignError", "Verification",
    "centralized_design", "check_detectable", "check_graph", "check_observable", "place_estimator_poles",
    "points_to_check", "reduce_outputs", "still_certified", "synthesize_gains", "verify_gains",
]
