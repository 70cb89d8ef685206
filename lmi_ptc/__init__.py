"""lmi_ptc — matrix-pencil and LMI design of prescribed-time leader-following consensus.

The modules follow the design pipeline of the paper (Ye, Wen, Song); notation and conventions
are in docs/conventions.md, what the toolbox found about the paper in docs/findings.md:

===================  =============================================================================
``paper``            the example's data (the bottom layer)
``model``            the graph, the agents and the closed-loop matrices (conventions §1–2)
``synthesis``        Pc and P0 from the Lyapunov inequalities (58) and (17), as SDPs
``eigen``            extreme eigenvalues and the residuals of matrix inequalities (conventions §4)
``pencil``           symmetric pencils and their thresholds (conventions §2, §4)
``eigenbasis``       the Laplacian eigenbasis, the structure used for scale (conventions §6)
``spectrum``         the spectrum of Lbar: its eigenvalues or a rigorous enclosure (conventions §6)
``inequalities``     one builder per labelled matrix inequality of the paper
``error_systems``    the error system (33) with theta frozen (conventions §5.2, §8)
``design``           Theorems 2, 3 and 4, every constant with its certificate
``robust``           direct LMIs: pencil vs LMI, certified sensitivity, GEVP (conventions §5)
``simulation``       closed-loop simulation of the protocols, in original coordinates
``studies``          conservatism sweeps, empirical limits and plots
``examples``         the paper's worked example and its reproduction table
``config``, ``cli``  configuration files and the command line ``lmi-ptc``
``solver``           Clarabel statuses and their mapping
``tolerances``       every numerical tolerance, guard and search budget
``exceptions``       the error and warning classes
===================  =============================================================================

Modules whose name starts with an underscore (``_validation``, ``_results``) and the modules
documented as internal (``simulation.closed_loop``, ``simulation.integrators``,
``robust.common``, ``robust.bisection``) are shared internals: their names may change.
"""

from ._lazy import lazy_names
from .exceptions import (ConfigError, ExecutorError, GraphError, InfeasibleError, JournalError,
                         LmiPtcError, LoadError, MemoryBudgetError, ModelError, NotCertifiedError,
                         NotHurwitzError, PencilError, SensitivityError, SimulationWarning,
                         SolverError, SweepInterrupted)

__version__ = "0.1.0"

__all__ = [
    "provenance",
    "Network", "ConsensusProblem", "to_json", "from_json", "save", "load",
    "SynthesisResult", "synthesize_output_feedback", "synthesize_state_feedback",
    "OutputFeedbackDesign", "StateFeedbackDesign", "PracticalDesign",
    "design_output_feedback", "design_state_feedback", "design_practical",
    "pencil",
    "simulation", "simulate", "SimulationResult", "SimulationWarning", "robot_manipulators",
    "inequalities", "robust",
    "compare_pencil_lmi", "certified_delta_theta", "min_b_gevp", "constant_theta_limit",
    "conservatism_table", "design_real_loop", "codesign",
    "LmiPtcError", "ModelError", "GraphError", "NotHurwitzError", "SensitivityError",
    "PencilError", "SolverError", "InfeasibleError", "NotCertifiedError", "ConfigError",
    "JournalError", "LoadError", "ExecutorError", "SweepInterrupted", "MemoryBudgetError",
]

#: Where each public name lives; it is imported on first use (PEP 562), so that
#: ``import lmi_ptc`` and ``lmi-ptc --help`` load neither cvxpy nor scipy nor matplotlib.
_LAZY = {
    "provenance": "._provenance",
    "to_json": "._results", "from_json": "._results", "save": "._results", "load": "._results",
    "Network": ".model", "ConsensusProblem": ".model",
    "SynthesisResult": ".synthesis", "synthesize_output_feedback": ".synthesis",
    "synthesize_state_feedback": ".synthesis",
    "OutputFeedbackDesign": ".design", "PracticalDesign": ".design",
    "StateFeedbackDesign": ".design", "design_output_feedback": ".design",
    "design_practical": ".design", "design_state_feedback": ".design",
    "SimulationResult": ".simulation", "robot_manipulators": ".simulation",
    "simulate": ".simulation",
    "certified_delta_theta": ".robust", "compare_pencil_lmi": ".robust",
    "conservatism_table": ".robust", "constant_theta_limit": ".robust",
    "design_real_loop": ".robust", "min_b_gevp": ".robust", "codesign": ".robust",
}
#: Subpackages and modules reachable as attributes (``lmi_ptc.robust``), imported on first use.
_SUBMODULES = ("inequalities", "pencil", "robust", "simulation", "design", "studies", "model",
               "synthesis", "examples", "config", "cli", "eigen", "eigenbasis", "error_systems",
               "lyapunov", "paper", "solver", "spectrum", "tolerances", "exceptions")


__getattr__, __dir__ = lazy_names(__name__, _LAZY, _SUBMODULES)
