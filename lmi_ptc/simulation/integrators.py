"""The stiff integrators of :func:`~lmi_ptc.simulation.simulate` (internal; its names may change;
tests and benchmarks may use it).

:data:`INTEGRATORS` is the one table of methods: each :class:`Integrator` says how it
integrates a segment between restarts, which Jacobian form (dense, banded, sparse) it
takes, and with which of scipy's step-by-step solvers a segment it does not finish is
repeated (so that a failure or a divergence is located exactly). Adding an integrator
is one entry. :func:`choose_integrator` resolves ``method="auto"`` and picks the
Jacobian form and the fallback for a closed loop; :func:`integrate_segment` runs a
segment with them.

* ``"LSODA"``: ODEPACK's LSODA through :func:`scipy.integrate.odeint`, the whole
  segment in compiled code, dense or banded Jacobian; fallback scipy's LSODA.
* ``"CVODE"``: SUNDIALS CVODE (BDF, orders 1 to 5) through the optional package
  scikit-sundae, dense, banded or sparse (SuperLU_MT) Jacobian; fallback scipy's
  LSODA (banded) or BDF.
* ``"BDF"``, ``"Radau"``: scipy's solvers step by step with the sparse Jacobian,
  checked for divergence after every step.
* ``"dopri"``: an explicit Dormand-Prince pair (:mod:`~lmi_ptc.simulation.dopri`) whose
  whole step loop and right-hand side are compiled by numba, for the loops the compiled
  right-hand side covers with a theta that is the continuous adversary's or constant between
  restarts; fallback scipy's LSODA (dense Jacobian).
* ``"expm"``: no integrator: the linear loop (no F) under piecewise-constant theta propagated
  exactly by matrix exponentials (:mod:`~lmi_ptc.simulation.exact`), dense or split in the
  Laplacian eigenbasis.
"""

import contextlib
from dataclasses import dataclass, field
import io
import threading
from typing import Callable, Optional
import warnings

import numpy as np
from scipy.integrate import BDF, LSODA, Radau, odeint

from ..exceptions import ModelError
from ..tolerances import (BAND_MAX, CVODE_BAND_MAX_SIZE, CVODE_STALL_CALLS, CVODE_STEP_RESOLUTION,
                          DENSE_JACOBIAN_MAX, DIVERGENCE_LIMIT, ODEPACK_SAME_T_ULPS, STALL_CALLS,
                          TINY)

__all__ = ["Segment", "StepControl", "Plan", "Integrator", "INTEGRATORS", "METHODS",
           "choose_integrator", "integrate_segment", "import_cvode", "diverged_rows"]

#: scipy's step-by-step solvers, by name (the fallbacks of the compiled paths).
_STEPPERS = {"Radau": Radau, "BDF": BDF, "LSODA": LSODA}


@dataclass(frozen=True)
class Segment:
    """One integrated segment: samples ``s`` (in (s0, s1]), states ``y`` (len(s), size),
    ``status`` ("finished", "failed", "diverged", "max_steps"), where it stopped (``s_last``),
    the solver's message, its step count (None when not known) and LU decompositions."""

    s: np.ndarray
    y: np.ndarray
    status: str
    s_last: float
    message: str
    steps: Optional[int]
    nlu: int


@dataclass(frozen=True)
class StepControl:
    """Tolerances of a run: ``atol`` per state of z (in the plan's layout) or one value."""

    rtol: float
    atol: object
    max_step: float


@dataclass(frozen=True)
class Plan:
    """What :func:`choose_integrator` decided for a closed loop.

    ``method`` is the resolved name, ``form`` the Jacobian form, ``fallback`` scipy's
    step-by-step solver, ``fun``/``jac`` the right-hand side and Jacobian of that path
    (in the banded layout when ``perm`` is set), ``options`` its extra keywords.
    """

    loop: object
    method: str
    form: str
    fallback: str
    label: str
    fun: Callable
    jac: Callable
    perm: Optional[np.ndarray] = None
    band: Optional[tuple] = None
    options: dict = field(default_factory=dict)

    def to_agents(self, y):
        """States (k, size) of this plan's layout back in the agent-major one."""
        if self.perm is None or not y.size:
            return y
        out = np.empty_like(y)
        out[:, self.perm] = y
        return out

    def state_atol(self, atol, n):
        """``atol`` (a float, or (n,) per state of an agent) for every state of z."""
        if not np.ndim(atol):
            return atol
        # z = [x; xhat], agent-major, n states an agent
        atol_z = atol[np.arange(self.loop.size) % n]
        return atol_z if self.perm is None else atol_z[self.perm]


class _RunGuard:
    """Stops a compiled integrator's run with FloatingPointError (its caller then repeats the
    segment step by step, which reports the failure) when it stalls at one t or its right-hand
    side is not finite.

    ``before(s)`` on each call: calls within ``same_rtol |s|`` of the previous one count as the
    same t, and more than ``max_same`` of them in a row are a stall; a step that is not the same
    t but shorter than ``resolution |s|`` is one too. ``after(f)`` checks f and returns it.
    """

    def __init__(self, max_same, same_rtol=0.0, resolution=0.0):
        self.max_same, self.same_rtol, self.resolution = max_same, same_rtol, resolution
        self.last, self.same = None, 0

    def before(self, s):
        last, self.last = self.last, s
        if last is not None and abs(s - last) <= self.same_rtol * max(abs(s), TINY):
            self.same += 1
            if self.same > self.max_same:
                raise FloatingPointError("step size below the resolution of t")
            return
        self.same = 0
        if last is not None and abs(s - last) < self.resolution * abs(s):
            raise FloatingPointError(f"step size {abs(s - last):.3g} at the resolution of "
                                     f"t = {s:.17g}")

    @staticmethod
    def after(f):
        # a finite f whose sum overflows only sends the segment step by step
        if not np.isfinite(f.sum()):
            raise FloatingPointError("non-finite right-hand side")
        return f


def diverged_rows(y):
    """Which rows (samples) of ``y`` are not finite or exceed DIVERGENCE_LIMIT in magnitude."""
    y = np.atleast_2d(y)
    return ~np.all(np.isfinite(y), axis=1) | (np.abs(y).max(axis=1, initial=0.0)
                                              > DIVERGENCE_LIMIT)


def _diverged(y):
    return bool(diverged_rows(y).any())


# -- the compiled paths: (plan, s0, s1, y0, samples, control, budget) -> (Segment or None, note)

def _odepack_segment(plan, s0, s1, y0, samples, control, max_steps):
    """The LSODA path: the whole segment in ODEPACK (``scipy.integrate.odeint``), no per-step
    Python. None when ODEPACK did not finish cleanly."""
    pts = np.concatenate([[s0], samples])
    kw = dict(ml=plan.band[0], mu=plan.band[1]) if plan.band is not None else {}
    # ODEPACK goes on (with warnings) when t + h == t: calls within a few ulp count as one t
    guard = _RunGuard(STALL_CALLS, same_rtol=ODEPACK_SAME_T_ULPS * np.finfo(float).eps)
    fun = plan.fun

    def guarded(s, y):
        guard.before(s)
        return guard.after(fun(s, y))

    hmax = 0.0 if not np.isfinite(control.max_step) else control.max_step
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            y, info = odeint(guarded, y0, pts, Dfun=plan.jac, tfirst=True, full_output=True,
                             rtol=control.rtol, atol=control.atol, hmax=hmax, mxstep=int(max_steps),
                             **kw)
        except Exception:  # a callback failed (overflow in a diverging run): redo step by step
            return None, ""
    if info.get("message") != "Integration successful." or _diverged(y):
        return None, ""
    steps = int(info["nst"][-1]) if len(info.get("nst", [])) else 0
    return Segment(pts[1:], y[1:], "finished", float(s1), "", steps, 0), ""


def import_cvode():
    """scikit-sundae's CVODE class, or a ModelError saying how to install it."""
    try:
        from sksundae.cvode import CVODE
    except ImportError as exc:
        raise ModelError("method='CVODE' needs the optional package scikit-sundae "
                         "(SUNDIALS CVODE): pip install 'lmi_ptc[sundials]'") from exc
    return CVODE


def _cvode_jacobian(plan):
    """CVODE's Jacobian callback and linear-solver options for the plan's form."""
    loop = plan.loop
    if plan.form == "banded":
        lband, uband, brow, bcol = loop.band
        rows = brow - uband + bcol                  # back from band storage to (row, column)

        def jacfn(s, zp, _f, JJ):
            JJ[rows, bcol] = loop.jac_data_banded(s, zp)
        return jacfn, dict(linsolver="band", lband=lband, uband=uband)
    if plan.form == "sparse":
        def jacfn(s, z, _f, JJ):
            JJ[:] = loop.jac_data(s, z)
        return jacfn, dict(linsolver="sparse", sparsity=loop.sparsity_pattern(), nthreads=1)

    def jacfn(s, z, _f, JJ):
        JJ[loop.jac_rows, loop.jac_cols] = loop.jac_data(s, z)
    return jacfn, dict(linsolver="dense")


def _cvode_segment(plan, s0, s1, y0, samples, control, max_steps):
    """The CVODE path: SUNDIALS CVODE (BDF, orders 1-5, via scikit-sundae) over the whole segment.

    The right-hand side writes into CVODE's own vector; the Jacobian's nonzeros go into the
    template scikit-sundae provides. The segment's step count is None (scikit-sundae does not
    expose it). None and what CVODE said when it did not finish cleanly.
    """
    CVODE = import_cvode()
    loop = plan.loop
    jacfn, options = _cvode_jacobian(plan)
    # As for ODEPACK; a step within CVODE_STEP_RESOLUTION of |s| stops the run before t + h == t,
    # where SUNDIALS would log warnings to stderr. (A floor on the step, CVODE's min_step, would do
    # the same but changed CVODE's step sequence: 1.6 times the steps on 1000 followers.)
    guard = _RunGuard(CVODE_STALL_CALLS, resolution=CVODE_STEP_RESOLUTION)
    layout = "banded" if plan.form == "banded" else "agents"

    def rhsfn(s, z, out):
        guard.before(s)
        guard.after(loop.rhs_into(s, z, out, layout))

    if np.isfinite(control.max_step):
        options["max_step"] = float(control.max_step)
    with warnings.catch_warnings():
        # scikit-sundae notes that our jacfn replaces its own sparse approximation
        warnings.simplefilter("ignore")
        solver = CVODE(rhsfn, jacfn=jacfn, rtol=control.rtol, atol=control.atol,
                       max_num_steps=int(max_steps), **options)
        log = io.StringIO()   # scikit-sundae prints SUNDIALS' error messages
        try:
            with contextlib.redirect_stdout(log):
                res = solver.solve(np.concatenate([[s0], samples]),
                                   np.ascontiguousarray(y0, dtype=float))
        except Exception as exc:  # a callback failed (overflow in a diverging run): step by step
            return None, f"{type(exc).__name__}: {exc}"
    y = np.asarray(res.y, dtype=float)
    if not res.success or y.shape[0] != samples.size + 1 or _diverged(y):
        if res.success:
            return None, f"a state became non-finite or exceeded {DIVERGENCE_LIMIT:.0e}"
        return None, " ".join(log.getvalue().split()) or str(res.message)
    return Segment(samples, y[1:], "finished", float(s1), "", None, 0), ""


# -- the step-by-step path ---------------------------------------------------------------------

def _step_by_step(plan, s0, s1, y0, samples, control, max_steps):
    """Step scipy's ``plan.fallback`` from s0 to s1, sampling by dense output at ``samples``.

    Stops early when a state exceeds :data:`~lmi_ptc.tolerances.DIVERGENCE_LIMIT` or is not
    finite (checked after every step), when the solver fails, or after ``max_steps`` steps; the
    warnings scipy raised are added to the message of a segment that did not finish.
    """
    options = dict(rtol=control.rtol, atol=control.atol, max_step=control.max_step, **plan.options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        solver = _STEPPERS[plan.fallback](plan.fun, s0, y0, s1, jac=plan.jac, **options)
        out = _step_segment(solver, s0, y0, samples, max_steps)
    if out.status != "finished" and caught:
        said = "; ".join(str(w.message) for w in caught)
        out = Segment(out.s, out.y, out.status, out.s_last,
                      (out.message + "; " if out.message else "") + said, out.steps, out.nlu)
    return out


def _dense_samples(solver, pts, y_new):
    """States at the sample points ``pts`` of the last step (its end exactly, if a sample)."""
    if pts[-1] != solver.t:
        return solver.dense_output()(pts).T
    inner = pts[:-1]
    Y = solver.dense_output()(inner).T if inner.size else np.empty((0, y_new.size))
    return np.vstack([Y, y_new[None, :]])


def _step_segment(solver, s0, y0, samples, max_steps):
    ss, ys = [], []
    idx, steps, status, message = 0, 0, "finished", ""
    last_good = (s0, np.array(y0, dtype=float))
    while solver.status == "running":
        s_old = solver.t
        message = solver.step()
        steps += 1
        if solver.status == "failed":
            status = "failed"
            break
        y_new = solver.y
        if _diverged(y_new):
            status = "diverged"
            break
        last_good = (solver.t, y_new)
        j = int(np.searchsorted(samples, solver.t, side="right"))
        if j > idx:
            ss.append(samples[idx:j])
            ys.append(_dense_samples(solver, samples[idx:j], y_new))
            idx = j
        if steps >= max_steps and solver.status == "running":
            status = "max_steps"
            break
        if solver.t == s_old:
            status, message = "failed", "the step size became zero"
            break
    if status != "finished":
        # end the record with the last valid state, where the integration stopped
        s_good, y_good = last_good
        if s_good > (ss[-1][-1] if ss else s0):
            ss.append(np.array([s_good]))
            ys.append(np.array(y_good, dtype=float)[None, :])
    s_out = np.concatenate(ss) if ss else np.empty(0)
    y_out = np.concatenate(ys) if ys else np.empty((0, np.size(y0)))
    nlu = int(getattr(solver, "nlu", 0) or 0)
    return Segment(s_out, y_out, status, float(solver.t), message or "", steps, nlu)


# -- the table ---------------------------------------------------------------------------------

def _unlimited():
    return np.inf


def _cvode_band_max_size():
    return CVODE_BAND_MAX_SIZE   # read at call time (tests lower it)


@dataclass(frozen=True)
class Integrator:
    """An entry of :data:`INTEGRATORS`.

    Attributes
    ----------
    segment : callable or None
        ``segment(plan, s0, s1, y0, samples, control, max_steps) -> (Segment or None, note)``,
        the compiled path (None: the method is scipy's step-by-step solver itself). None as
        the segment means "repeat it step by step with the fallback"; ``note`` says why.
    small_form, large_form : str
        Jacobian form up to :data:`~lmi_ptc.tolerances.DENSE_JACOBIAN_MAX` states, and above it
        when the banded form is not taken.
    bands : bool
        Takes the banded form (reverse Cuthill-McKee) above DENSE_JACOBIAN_MAX states when the
        band is at most :data:`~lmi_ptc.tolerances.BAND_MAX` wide and the system has at most
        ``band_max_size()`` states.
    fallback : dict
        Jacobian form -> scipy's step-by-step solver that repeats a segment not finished.
    label_prefix : str
        Put before the Jacobian form in ``info["method"]``.
    require : callable or None
        Raises ModelError when the method's package is missing.
    check : callable or None
        ``check(loop)`` raises ModelError when the method cannot run that closed loop.
    form_of : callable or None
        ``form_of(loop)``: the method's own form for a loop (instead of the Jacobian forms).
    """

    segment: Optional[Callable]
    small_form: str
    large_form: str
    bands: bool
    fallback: dict
    label_prefix: str = ""
    band_max_size: Callable = _unlimited
    require: Optional[Callable] = None
    check: Optional[Callable] = None
    form_of: Optional[Callable] = None


# the exact propagation imports this module's Segment: it is imported when first used
def _exact_segment(*args):
    from .exact import exact_segment
    return exact_segment(*args)


# the explicit compiled path imports this module's Segment too
def _dopri_segment(*args):
    from .dopri import dopri_segment
    return dopri_segment(*args)


def _check_dopri(loop):
    from .dopri import check_dopri
    check_dopri(loop)


def _check_exact(loop):
    from .exact import check_exact
    check_exact(loop)


def _exact_form(loop):
    from .exact import exact_form
    return exact_form(loop)


#: The methods, by name (the order is that of the error message for an unknown method).
INTEGRATORS = {
    "Radau": Integrator(None, "sparse", "sparse", False, {"sparse": "Radau"}),
    "BDF": Integrator(None, "sparse", "sparse", False, {"sparse": "BDF"}),
    "LSODA": Integrator(_odepack_segment, "dense", "dense", True,
                        {"dense": "LSODA", "banded": "LSODA"}),
    "CVODE": Integrator(_cvode_segment, "dense", "sparse", True,
                        {"dense": "BDF", "banded": "LSODA", "sparse": "BDF"},
                        label_prefix="SUNDIALS via scikit-sundae; ",
                        band_max_size=_cvode_band_max_size, require=import_cvode),
    "dopri": Integrator(_dopri_segment, "dense", "dense", False, {"dense": "LSODA"},
                        label_prefix="explicit Runge-Kutta compiled by numba; LSODA fallback, ",
                        check=_check_dopri),   # numba's presence included
    "expm": Integrator(_exact_segment, "dense", "eigenbasis", False,
                       {"dense": "BDF", "eigenbasis": "BDF", "sparse": "BDF"},
                       label_prefix="exact, piecewise-constant theta; ", check=_check_exact,
                       form_of=_exact_form),
}

#: What ``simulate(method=...)`` accepts.
METHODS = ("auto",) + tuple(INTEGRATORS)


def choose_integrator(loop, method):
    """The integrator, Jacobian form and fallback for a closed loop.

    ``"auto"`` is LSODA with the dense Jacobian up to DENSE_JACOBIAN_MAX states, with the
    banded one above when the reverse Cuthill-McKee band is at most BAND_MAX wide, and BDF
    with the sparse Jacobian otherwise. A named method takes its own forms
    (:class:`Integrator`).

    Parameters
    ----------
    loop : ClosedLoop
    method : str
        A key of :data:`METHODS` (already checked).

    Returns
    -------
    Plan
    """
    if method != "auto" and INTEGRATORS[method].require is not None:
        INTEGRATORS[method].require()
    if method != "auto" and INTEGRATORS[method].check is not None:
        INTEGRATORS[method].check(loop)
    if method != "auto" and INTEGRATORS[method].form_of is not None:
        entry = INTEGRATORS[method]
        return _plan(loop, method, entry, entry.form_of(loop), None, None)
    large = loop.size > DENSE_JACOBIAN_MAX
    perm = band = None
    if large and (method == "auto" or INTEGRATORS[method].bands):
        perm, lband, uband = loop.banded_ordering()
        band = (lband, uband) if lband + uband + 1 <= BAND_MAX else None
    if method == "auto":
        method = "LSODA" if not large or band is not None else "BDF"
    entry = INTEGRATORS[method]
    if not large:
        form = entry.small_form
    elif entry.bands and band is not None and loop.size <= entry.band_max_size():
        form = "banded"
    else:
        form = entry.large_form
    return _plan(loop, method, entry, form, perm, band)


def _plan(loop, method, entry, form, perm, band):
    """The :class:`Plan` of a method and a Jacobian form."""
    fallback = entry.fallback[form]
    if form == "banded":
        lband, uband = band
        label = (f"{method} ({entry.label_prefix}banded Jacobian, lband={lband}, uband={uband}, "
                 f"reverse Cuthill-McKee order)")
        options = dict(lband=lband, uband=uband) if fallback == "LSODA" else {}
        return Plan(loop, method, form, fallback, label, loop.rhs_permuted, loop.jac_banded,
                    perm=perm, band=band, options=options)
    jac = loop.jac_dense if fallback == "LSODA" else loop.jac
    what = "matrix exponentials" if entry.form_of is not None else "Jacobian"
    label = f"{method} ({entry.label_prefix}{form} {what})"
    return Plan(loop, method, form, fallback, label, loop.rhs, jac)


# the step-by-step path records scipy's warnings (warnings.catch_warnings: not thread-safe), and
# the dopri runs of an empirical limit may run in two threads
_STEPPING = threading.Lock()


def integrate_segment(plan, s0, s1, y0, samples, control, max_steps):
    """Integrate from s0 to s1 (``samples`` in (s0, s1], ``y0`` in the plan's layout).

    The method's compiled path first, if it has one; a segment it does not finish is repeated
    step by step with scipy's ``plan.fallback``.

    Returns
    -------
    Segment
    note : str
        What the compiled path said when it did not finish ("" otherwise).
    """
    segment, note = None, ""
    with np.errstate(over="ignore", invalid="ignore"):
        compiled = INTEGRATORS[plan.method].segment
        if compiled is not None:
            segment, note = compiled(plan, s0, s1, y0, samples, control, max_steps)
        if segment is None:
            with _STEPPING:
                segment = _step_by_step(plan, s0, s1, y0, samples, control, max_steps)
    return segment, note
