"""robustrel: reliability-based measures of structural control robustness.

Probability of instability, of RMS response exceedance and of RMS control exceedance for a
controlled LTI structure with random parameters (Spencer et al., Structural Safety 15, 1994), with
interchangeable, pluggy-registered back-ends.

What a user poses a problem with and reads the answer from is here; what a back-end needs
besides is in :mod:`robustrel.plugin`.  Every other module whose name starts with ``_`` is
private.
"""

from __future__ import annotations

from ._api import analyze, backends
from ._closed_loop import ClosedLoop
from ._controllers import Controller, LTIController, StaticGain
from ._delay import Delay
from ._devices import ActiveBrace, ActiveMassDriver, ActiveTendon, Device
from ._distributions import (
    deterministic,
    lognormal,
    marginal,
    normal,
    truncated_normal,
    uniform,
)
from ._domains import Domain, nonnegative, positive
from ._limit_states import (
    EvaluationCounter,
    FunctionLimitState,
    LimitState,
    LimitStateEvaluator,
)
from ._linear_structures import Affine, LinearStructure, ModalDamping, RayleighDamping
from ._parameters import Parameter, ParameterSpace
from ._problem import ReliabilityProblem
from ._problem_file import load_problem_file
from ._response import rms
from ._results import DesignPoint, ReliabilityResult
from ._rms_limit_states import RMSControl, RMSResponse
from ._shear_building import ShearBuilding
from ._stability import Stability
from ._state_space import StateSpaceStructure
from ._structures import Structure
from .errors import (
    AnalysisError,
    BackendNotFoundError,
    CapabilityError,
    ModelError,
    ResultError,
    RobustrelError,
)

__version__ = "0.1.0"

__all__ = [
    "ActiveBrace",
    "ActiveMassDriver",
    "ActiveTendon",
    "Affine",
    "AnalysisError",
    "BackendNotFoundError",
    "CapabilityError",
    "ClosedLoop",
    "Controller",
    "Delay",
    "DesignPoint",
    "Device",
    "Domain",
    "EvaluationCounter",
    "FunctionLimitState",
    "LTIController",
    "LimitState",
    "LimitStateEvaluator",
    "LinearStructure",
    "ModalDamping",
    "ModelError",
    "Parameter",
    "ParameterSpace",
    "RMSControl",
    "RMSResponse",
    "RayleighDamping",
    "ReliabilityProblem",
    "ReliabilityResult",
    "ResultError",
    "RobustrelError",
    "ShearBuilding",
    "Stability",
    "StateSpaceStructure",
    "StaticGain",
    "Structure",
    "analyze",
    "backends",
    "deterministic",
    "load_problem_file",
    "lognormal",
    "marginal",
    "nonnegative",
    "normal",
    "positive",
    "rms",
    "truncated_normal",
    "uniform",
]
