"""Exception and warning classes of lmi_ptc.

Every error a user can meet subclasses :class:`ValueError` (bad input) or
:class:`RuntimeError` (a computation that could not deliver what was asked),
names the argument or the inequality concerned, and says what was found.
Warnings go through :mod:`warnings` with the classes below.
"""

__all__ = [
    "LmiPtcError",
    "ModelError",
    "MemoryBudgetError",
    "GraphError",
    "NotHurwitzError",
    "SensitivityError",
    "PencilError",
    "SolverError",
    "InfeasibleError",
    "NotCertifiedError",
    "ConfigError",
    "JournalError",
    "LoadError",
    "ExecutorError",
    "SweepInterrupted",
    "SimulationWarning",
]


class LmiPtcError(Exception):
    """Base class of every error raised by lmi_ptc."""


class ModelError(LmiPtcError, ValueError):
    """An argument of the problem model has the wrong shape, type or value."""


class MemoryBudgetError(ModelError, MemoryError):
    """A request whose estimated memory exceeds the budget, refused before anything is allocated:
    dense matrices, a simulation's samples, or an SDP's Clarabel solve (docs/conventions.md §6).

    A :class:`ModelError` (the request is too large for this machine's settings) and a
    :class:`MemoryError` (what numpy raises for the same request, and what Clarabel's Rust code
    cannot raise: it aborts the process), so that ``except MemoryError`` catches both.

    Attributes
    ----------
    need : float
        The estimate, bytes.
    budget : float
        The budget it exceeds, bytes (:data:`lmi_ptc.tolerances.DENSE_MEMORY_MAX_BYTES`, or the
        process's address-space limit when that is smaller).
    """

    def __init__(self, message, *, need=None, budget=None):
        super().__init__(message)
        self.need = need
        self.budget = budget


class GraphError(ModelError):
    """The graph is not a weighted undirected graph with Lbar positive definite
    (asymmetric or negative weights, disconnected, or no pinned follower)."""


class NotHurwitzError(ModelError):
    """A closed-loop matrix (``Ac`` or ``A0``, docs/conventions.md §2) is not Hurwitz."""


class SensitivityError(ModelError):
    """A sensor-sensitivity error ``delta_theta`` is outside ``[0, 1)``."""


class PencilError(LmiPtcError, ValueError):
    """A matrix pencil is not of a form whose eigenvalues are meaningful here:
    its second matrix is indefinite, or the pencil is singular
    (``det(Q1 - s Q2)`` identically zero)."""


class SolverError(LmiPtcError, RuntimeError):
    """The SDP solver did not return an accurate solution.

    Attributes
    ----------
    status : str
        The solver's own status string (e.g. Clarabel's ``"MaxIterations"``).
    problem : str
        Which SDP failed.
    """

    def __init__(self, message, *, status=None, problem=None):
        super().__init__(message)
        self.status = status
        self.problem = problem


class InfeasibleError(SolverError):
    """The SDP is infeasible (the solver's certificate of infeasibility)."""


class NotCertifiedError(LmiPtcError, RuntimeError):
    """A design constant cannot be certified by its matrix inequality.

    Attributes
    ----------
    failed : tuple of str
        Names of the certificates that do not hold.
    design : object or None
        The design computed with ``strict=False``, marked non-certified.
    """

    def __init__(self, message, *, failed=(), design=None):
        super().__init__(message)
        self.failed = tuple(failed)
        self.design = design


class ConfigError(LmiPtcError, ValueError):
    """A configuration file has an unknown section or key, or a value of the wrong type."""


class JournalError(LmiPtcError, ValueError):
    """A sweep journal cannot be used: it belongs to another study (another fingerprint), it is
    not a sweep journal, or it exists and neither resuming nor overwriting was asked for."""


class LoadError(LmiPtcError, ValueError):
    """A saved result cannot be loaded back (:func:`lmi_ptc.from_json`, :func:`lmi_ptc.load`):
    its type is not one the toolbox saves, a field is missing or unknown, or a saved object does
    not rebuild (the message names the type and the field)."""


class ExecutorError(LmiPtcError, RuntimeError):
    """The local process pool cannot run a sweep: its workers die before they start a row, most
    often because the calling script lacks the ``if __name__ == "__main__":`` guard."""


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by an interrupt (SIGINT, Ctrl-C), its finished rows kept.

    A :class:`KeyboardInterrupt`, so that code which stops on Ctrl-C still stops.

    Attributes
    ----------
    table : SweepTable
        The rows finished before the interrupt (a subset of the grid, in its order).
    total : int
        The number of configurations of the sweep.
    journal : str or None
        The journal holding the finished rows (resume from it), if the sweep had one.
    """

    def __init__(self, message, *, table, total, journal=None):
        super().__init__(message)
        self.table = table
        self.total = total
        self.journal = journal


class SimulationWarning(UserWarning):
    """A simulation input that is allowed but outside what the analysis covers."""
