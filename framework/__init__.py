"""robustrel: reliability-based measures of structural control robustness.

Probability of instability, of RMS response exceedance and of RMS control exceedance for a
controlled LTI structure with random parameters (Spencer et al., Structural Safety 15, 1994), with
interchangeable, pluggy-registered back-ends.

What a user poses a problem with and reads the answer from is here; what a back-end needs
besides is in :mod:`robustrel.plugin`.  The other public modules are :mod:`robustrel.control.design`
(controller design), :mod:`robustrel.testing` (the back-end conformance suite),
:mod:`robustrel.compare` (cross-method comparison), :mod:`robustrel.reports.comparison` and
:mod:`robustrel.reports.html` (reports), :mod:`robustrel.paper.reproduction` and
:mod:`robustrel.paper.spencer1994` (the paper), and :mod:`robustrel.cli`; every other module is
the implementation and may change.
"""

from __future__ import annotations

# first, before the heavy imports: on the command line, Ctrl-C while robustrel is still
# importing gives one line and exit status 130 (nothing happens in a program importing it)
from robustrel.cli.interrupts import guard_start as _guard_start

_guard_start()

from robustrel.control.closed_loop import ClosedLoop, ClosedLoopMatrices
from robustrel.control.controllers import Controller, LTIController, StaticGain
from robustrel.control.delay import Delay
from robustrel.errors import (
    AnalysisError,
    BackendNotFoundError,
    CapabilityError,
    ModelError,
    ResultError,
    RobustrelError,
)
from robustrel.execution.executors import Executor, make_executor
from robustrel.limit_states.limit_state import (
    EvaluationCounter,
    FunctionLimitState,
    LimitState,
    LimitStateEvaluator,
)
from robustrel.limit_states.rms import RMSControl, RMSResponse
from robustrel.limit_states.stability import Stability
from robustrel.limit_states.stationary_response import rms
from robustrel.problem_files.problem_file import load_problem_file
from robustrel.reliability.analyze import analyze, backends
from robustrel.reliability.design_point import DesignPoint
from robustrel.reliability.problem import ReliabilityProblem
from robustrel.reliability.results import ReliabilityResult
from robustrel.structures.affine import Affine
from robustrel.structures.damping import ModalDamping, RayleighDamping
from robustrel.structures.devices import ActiveBrace, ActiveMassDriver, ActiveTendon, Device
from robustrel.structures.linear_structure import LinearStructure
from robustrel.structures.shear_building import ShearBuilding
from robustrel.structures.state_space import StateSpaceStructure
from robustrel.structures.structure import Structure
from robustrel.uncertainty.distributions import (
    deterministic,
    lognormal,
    marginal,
    normal,
    truncated_normal,
    uniform,
)
from robustrel.uncertainty.domains import Domain, nonnegative, positive
from robustrel.uncertainty.parameter_space import Parameter, ParameterSpace

__version__ = "0.1.0"

#: The public names, in the groups of the API reference (docs/reference/api.md is generated
#: from this list: a comment starts a group).
__all__ = [  # noqa: RUF022 (grouped, not sorted)
    # Analysing a problem
    "analyze", "backends", "ReliabilityProblem", "load_problem_file",
    # Where it runs
    "make_executor", "Executor",
    # Random parameters
    "ParameterSpace", "Parameter", "normal", "lognormal", "uniform", "truncated_normal",
    "deterministic", "marginal", "Domain", "positive", "nonnegative",
    # Structures
    "Structure", "ShearBuilding", "LinearStructure", "StateSpaceStructure", "Affine",
    "RayleighDamping", "ModalDamping",
    # Control devices
    "Device", "ActiveTendon", "ActiveMassDriver", "ActiveBrace",
    # Controllers and the closed loop
    "Controller", "StaticGain", "LTIController", "Delay", "ClosedLoop", "ClosedLoopMatrices",
    "rms",
    # Limit states
    "LimitState", "Stability", "RMSResponse", "RMSControl", "FunctionLimitState",
    "LimitStateEvaluator", "EvaluationCounter",
    # Results
    "ReliabilityResult", "DesignPoint",
    # Errors
    "RobustrelError", "ModelError", "AnalysisError", "CapabilityError", "BackendNotFoundError",
    "ResultError",
]
