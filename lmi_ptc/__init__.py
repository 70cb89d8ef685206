"""lmi_ptc — matrix-pencil and LMI design of prescribed-time leader-following consensus.

The modules follow the design pipeline of the paper (Ye, Wen, Song):

``model``      the graph, the agents and the closed-loop matrices (SPEC §1–2)
``synthesis``  Pc and P0 from the Lyapunov inequalities (58) and (17)
``pencil``     symmetric pencils, thresholds and certificates (SPEC §2, §4)
``design``     Theorems 2, 3 and 4, every constant with its certificate
``lmi``        direct LMI feasibility: pencil vs LMI, certified sensitivity (SPEC §5)
``simulation`` closed-loop simulation of the protocols, in original coordinates
``studies``    conservatism sweeps, tables and plots
``examples``   the paper's worked example and its reproduction table
``solver``     Clarabel statuses and their mapping
``tolerances`` every numerical tolerance
``exceptions`` the error classes
"""

from .exceptions import (ConfigError, GraphError, InfeasibleError, LmiPtcError, ModelError, NotCertifiedError,
                         NotHurwitzError, PencilError, SensitivityError, SolverError)
from .model import ConsensusProblem, Network
from .synthesis import SynthesisResult, synthesize_output_feedback, synthesize_state_feedback
from .design import (OutputFeedbackDesign, PracticalDesign, StateFeedbackDesign, design_output_feedback,
                     design_practical, design_state_feedback)
from . import pencil
from . import simulation
from .simulation import SimulationResult, SimulationWarning, robot_manipulators, simulate
from . import robust
from .robust import (certified_delta_theta, compare_pencil_lmi, conservatism_table,
                     constant_theta_limit, min_b_gevp)

__version__ = "0.1.0"

__all__ = [
    "Network", "ConsensusProblem",
    "SynthesisResult", "synthesize_output_feedback", "synthesize_state_feedback",
    "OutputFeedbackDesign", "StateFeedbackDesign", "PracticalDesign",
    "design_output_feedback", "design_state_feedback", "design_practical",
    "pencil",
    "simulation", "simulate", "SimulationResult", "SimulationWarning", "robot_manipulators",
    "compare_pencil_lmi", "certified_delta_theta", "min_b_gevp", "constant_theta_limit", "conservatism_table",
    "LmiPtcError", "ModelError", "GraphError", "NotHurwitzError", "SensitivityError",
    "PencilError", "SolverError", "InfeasibleError", "NotCertifiedError", "ConfigError",
]
