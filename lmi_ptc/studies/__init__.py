"""Conservatism studies: sweeps over design choices, empirical limits, plots.

=============  =======================================================================
``sweep``      grids of configurations on any executor, the table of rows (the driver)
``rows``       one configuration's problem and measures
``networks``   the ``network`` axis: a study over the user's graphs (objects or files)
``journal``    finished rows on disk as they finish; resuming
``executors``  serial, any executor, local pools that survive a dead worker (internal)
``measures``   the named measures a sweep evaluates
``empirical``  the empirical sensitivity limit of a design (adversarial simulation)
``plots``      figures of a sweep
=============  =======================================================================

The conservatism table of one problem is :func:`lmi_ptc.robust.conservatism_table`.
"""

from .empirical import EmpiricalLimit, empirical_delta_theta_limit
from .measures import MEASURE_INFO, MEASURE_MODEL, MEASURES, ROBUST_METHODS
from .plots import plot_allowable_vs_n, plot_sweep
from .sweep import (AXES, SweepTable, build_problem, read_journal, run_configuration,
                    study_fingerprint, sweep)

__all__ = [
    "MEASURES",
    "MEASURE_INFO",
    "MEASURE_MODEL",
    "ROBUST_METHODS",
    "AXES",
    "SweepTable",
    "sweep",
    "run_configuration",
    "build_problem",
    "study_fingerprint",
    "read_journal",
    "plot_sweep",
    "plot_allowable_vs_n",
    "EmpiricalLimit",
    "empirical_delta_theta_limit",
]
