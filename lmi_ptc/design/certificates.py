"""Certificates of the designs: the registry of inequalities, the ledger, the strict policy.

Every constant that comes out of a pencil is the threshold of a matrix
inequality (:mod:`lmi_ptc.inequalities`); a design records that inequality's
residual under the constant's name in ``certificates``. A residual counts as
holding when it is at most ``CERTIFICATE_RTOL`` (non-strict inequalities) or
below ``-CERTIFICATE_RTOL`` (the strict ones, marked in :data:`CERTIFICATES`);
the allowable condition (49-2) is decided without slack (:data:`EXACT_CERTIFICATES`).
With ``strict=True`` a certificate that fails raises
:class:`~lmi_ptc.exceptions.NotCertifiedError` naming the inequality and the
remedy (:data:`REMEDIES`); with ``strict=False`` the design comes back with
``certified=False``, the failing names in ``failed`` and the reasons in ``notes``.
"""

from dataclasses import dataclass, field

import numpy as np

from .._results import Result, format_table, format_value
from ..error_systems import certificate_assumption, certified_model_phrase
from ..exceptions import ModelError, NotCertifiedError, PencilError
from ..tolerances import CERTIFICATE_RTOL

__all__ = ["CERTIFICATES", "EXACT_CERTIFICATES", "REMEDIES", "holds", "Ledger", "finish",
           "solve_threshold", "certify_on_returned", "DesignResult"]

#: name -> (equation label, inequality whose residual is reported, strict?)
CERTIFICATES = {
    "lyapunov_Pc": ("(58)", "c1 He(Pc Ac) + 2 I < 0", True),
    "lyapunov_P0": ("(58)", "He(P0 A0) + I <= 0", False),
    "delta_Ac": ("(59-A)", "He(Pc Ac) - delta_Ac diag{He(Pc Ac)} <= 0", False),
    "delta_A0": ("(59-A)", "He(P0 A0) - delta_A0 diag{He(P0 A0)} <= 0", False),
    "c": ("(c)", "Q_c2 + c Q_c1 <= 0  (Matrix-C)", False),
    "b": ("(b)", "b Q_b1 + Q_b2 <= 0  (Matrix-b)", False),
    "kappa_b_tilde": ("(kappa-1)", "Q_kb + kappa_b_tilde Q_ka <= 0", False),
    "kappa_b": ("(kappa-1)", "Q_kd + kappa_b Q_kc <= 0  (Matrix-K)", False),
    "allowable": ("(allowable)", "||Pc Ag kron(I_dtheta, I_n)||_2 - 1 <= 0  (49-2)", False),
    # Theorem 2
    "lyapunov_Ac": ("(17)", "He(Pc Ac) + I <= 0", False),
    "lyapunov_D": ("(17)", "I - He(Pc D) <= 0", False),
    "b_state": ("(26)", "Q1 + b Q2 <= 0  (14)", False),
    "kappa_2": ("(kappa)", "A_rho'|Pc|_e + |Pc|_e A_rho - kappa_2 diag{Pc} <= 0  (Matrix-P)",
                False),
    "kappa_1": ("(kappa)", "kappa_2 diag{Pc} - kappa_1 Pc <= 0  (Matrix-P)", False),
    # Theorem 4
    "b_star": ("(B)", "b Q_b1 + Q_b2* <= 0  (47-1)", False),
    "Kp": ("(Kp)", "kappa_b (t_f + delta) - kappa_a < 0", True),
    # direct robust LMIs (docs/conventions.md §5.2)
    "robust_decay": ("(dV-final)", "b He(P M(Theta)) + He(P D2) + kappa_a P <= 0 on the box",
                     False),
    "robust_decay_vertices": ("(dV-final)", "the vertex form at the S-procedure's P", False),
    "robust_decay_assembled": ("(dV-final)", "the full-block S-procedure LMI in the agent basis "
                               "at the eigenbasis design's assembled P", False),
    "kappa_b_young": ("(52)", "Q_phi(w) - kappa_b P <= 0  (Young's inequality, real loop)",
                      False),
}

#: name -> what to do when the certificate fails
REMEDIES = {
    "lyapunov_Pc": ("(58) is not met strictly, so -Q_b1 is singular or indefinite and no finite "
                    "b satisfies (47); synthesize Pc with a margin > 0 (e.g. margin=0.1)"),
    "lyapunov_P0": "(58) fails for P0; synthesize P0 from (58) (He(P0 A0) <= -(1 + mu) I)",
    "allowable": ("the sensitivity errors exceed the allowable bound; reduce delta_theta, or "
                  "synthesize with objective='allowable', or use lmi_ptc.robust's direct LMI"),
    "Kp": "(Kp) fails; increase kappa_a above kappa_b (t_f + delta)",
}


#: Certificates decided without slack: the allowable condition ``||Pc Ag kron(I_dtheta, I_n)||_2
#: <= 1`` is a norm computed to rounding, not a threshold met with equality, so a norm of
#: ``1 + 5e-10`` is not allowable.
EXACT_CERTIFICATES = frozenset({"allowable"})


def holds(name, residual):
    """Does the residual of certificate ``name`` hold (strictly where :data:`CERTIFICATES` says,
    without slack for :data:`EXACT_CERTIFICATES`)?"""
    strict = CERTIFICATES[name][2]
    if not np.isfinite(residual):
        return False
    if name in EXACT_CERTIFICATES:
        return residual <= 0.0
    return residual < -CERTIFICATE_RTOL if strict else residual <= CERTIFICATE_RTOL


class Ledger:
    """Collects residuals and failure reasons while a design is computed."""

    def __init__(self, residuals=None, notes=None):
        self.residuals = dict(residuals or {})
        self.notes = dict(notes or {})
        # the reason part of each note (a note is "<label> <inequality>: residual r; <reason>")
        self.reasons = {name: note.partition("; ")[2] for name, note in self.notes.items()}

    def record(self, name, residual, reason="", certified=True):
        """Record a residual; it fails when it does not hold or ``certified`` is False."""
        self.residuals[name] = float(residual)
        self.notes.pop(name, None)
        self.reasons.pop(name, None)
        if certified and holds(name, residual):
            return
        label, ineq, _ = CERTIFICATES[name]
        why = reason or REMEDIES.get(name, "")
        self.notes[name] = f"{label} {ineq}: residual {residual:.3g}" + (f"; {why}" if why else "")
        self.reasons[name] = why

    def recheck(self, name, residual):
        """Record ``name``'s residual again (on other matrices, or at a larger constant); a
        certificate that failed already keeps failing, for its reason."""
        self.record(name, residual, self.reasons.get(name, ""), name not in self.notes)

    def fail(self, name, reason):
        """Record a certificate that could not be computed (residual NaN) and why."""
        self.record(name, np.nan, reason)

    @property
    def failed(self):
        return tuple(self.notes)

    def fields(self):
        """The certificate fields of a result: ``certificates``, ``failed``, ``notes``,
        ``certified``."""
        return dict(certificates=dict(self.residuals), failed=self.failed, notes=dict(self.notes),
                    certified=not self.failed)


def finish(design, ledger, strict, what):
    """``design``, or :class:`NotCertifiedError` (carrying it) when ``strict`` and a certificate
    fails."""
    if strict and ledger.failed:
        lines = "; ".join(f"{k}: {v}" for k, v in ledger.notes.items())
        raise NotCertifiedError(f"{what} is not certified: {lines}", failed=ledger.failed,
                                design=design)
    return design


def solve_threshold(ledger, inequality):
    """Threshold of a :class:`~lmi_ptc.inequalities.ThresholdInequality`, its certificate
    recorded under the inequality's variable.

    Returns ``(value, pencil_value)``: the pencil's threshold (the extreme one over the blocks
    with a finite value) and the constant, ``max(pencil_value, lower)`` when the inequality has a
    lower bound (``b >= T``); both NaN when a pencil is not defined. A single block without a
    lower bound records its pencil's own residual; otherwise the residual is the inequality's at
    the constant, and it holds only if every block's threshold is certified.
    """
    name = inequality.variable
    try:
        results = inequality.thresholds()
    except PencilError as exc:
        ledger.fail(name, f"pencil not defined: {exc}")
        return float("nan"), float("nan")
    if inequality.lower is None and len(results) == 1:
        t = results[0]
        ledger.record(name, t.residual, t.reason, t.certified)
        return t.value, t.value
    finite = [t.value for t in results if np.isfinite(t.value)]
    pencil_value = inequality.combine(finite) if finite else float("nan")
    value = pencil_value
    if finite and inequality.lower is not None:
        value = max(pencil_value, inequality.lower)
    residual = inequality.residual(value) if finite else np.nan
    ledger.record(name, residual, "; ".join(t.reason for t in results if t.reason),
                  all(t.certified for t in results))
    return value, pencil_value


def certify_on_returned(ledger, value, returned):
    """A constant solved in another form (block by block in the eigenbasis), certified on
    ``returned``: its inequality built from the matrices the design hands over.

    The assembled ``Pc = W blockdiag(P_i) W'`` is that product in floating point, and where
    the pencil is ill-conditioned (b of order 1e8 on long weighted paths) its own threshold
    differs from the blocks' in the seventh digit. When the residual on ``returned`` does not
    hold, the constant is moved to ``returned``'s own threshold (never below ``value``), so the
    certificate is of the returned matrices. The residual recorded is ``returned``'s.

    Returns
    -------
    float
        The constant, certified on ``returned`` when the ledger says so.
    """
    name = returned.variable
    if not np.isfinite(value):
        return value
    residual = returned.threshold_residual(value)
    if not holds(name, residual):
        own = [t.value for t in returned.thresholds() if np.isfinite(t.value)]
        if own:
            value = (min if returned.maximize else max)(value, returned.combine(own))
            residual = returned.threshold_residual(value)
    ledger.recheck(name, residual)
    return value


_CERTIFICATE_FIELDS = ("certificates", "failed", "notes", "certified")


@dataclass(frozen=True, repr=False, kw_only=True)
class DesignResult(Result):
    """Base of the design results: their certificates, the problem's T, a short repr and the
    certificate report.

    Attributes
    ----------
    certificates : dict
        name -> residual of its matrix inequality (see :data:`CERTIFICATES`), computed on the
        matrices the design returns.
    failed : tuple of str
        The certificates that do not hold.
    notes : dict
        name -> why it failed.
    certified : bool
        Every certificate holds.
    """

    certificates: dict = field(default_factory=dict)
    failed: tuple = ()
    notes: dict = field(default_factory=dict)
    certified: bool = False

    _repr_fields = ("certified",)

    def to_dict(self, matrices=True):
        """As :meth:`Result.to_dict`, the certificate fields last."""
        d = super().to_dict(matrices)
        return {**{k: v for k, v in d.items() if k not in _CERTIFICATE_FIELDS},
                **{k: d[k] for k in _CERTIFICATE_FIELDS}}

    @property
    def T(self):
        """The prescribed time of the design's problem."""
        return self.problem.T

    def require_matrices(self, *names):
        """The design's matrices ``names``; a ModelError when one is None, as in a design loaded
        from a file saved without its matrices (``lmi_ptc.save(..., matrices=False)``, or
        ``lmi-ptc design --json`` without ``--matrices``)."""
        missing = [name for name in names if getattr(self, name) is None]
        if missing:
            raise ModelError(f"the design has no {' and no '.join(missing)}: it was loaded from a "
                             "file saved without its matrices (matrices=False, or lmi-ptc design "
                             "--json without --matrices); save it with them to use them")
        return tuple(getattr(self, name) for name in names)

    def __repr__(self):
        pb = self.problem
        return super().__repr__().replace("(", f"(N={pb.N}, n={pb.n}, T={pb.T:g}, ", 1)

    def certificate_table(self, entries):
        """The rows (constant, value, equation, residual, certificate) of ``entries`` as text:
        certificate names, or ``(certificate, attribute)`` pairs where the value is an attribute
        of another name (``("b_state", "b")``); Lyapunov inequalities have no value."""
        rows = []
        for entry in entries:
            name, attr = entry if isinstance(entry, tuple) else (entry, entry)
            if name not in self.certificates:
                continue
            value = "" if name.startswith("lyapunov") else format_value(getattr(self, attr, None))
            rows.append([attr, value, CERTIFICATES[name][0], f"{self.certificates[name]:.2e}",
                         "holds" if name not in self.failed else "FAILS"])
        return format_table(["constant", "value", "equation", "residual", "certificate"], rows)

    @property
    def assumption(self):
        """What the certificates assume (the error system and the leader), as a sentence."""
        return certificate_assumption(getattr(self, "model", "paper"))

    def certified_line(self):
        """``certified: yes`` or ``NO`` with the reasons, and of which model when the design
        has one (:func:`lmi_ptc.error_systems.certified_model_phrase`)."""
        model = getattr(self, "model", None)
        of = "" if model is None else f" ({certified_model_phrase(model)})"
        return "certified: " + ("yes" + of if self.certified
                                else "NO" + of + " — " + "; ".join(self.notes.values()))
