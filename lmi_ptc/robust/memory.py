"""The memory guard of the robust LMIs (internal): their cones and variables from the problem's
sizes alone, checked against the budget before CVXPY builds anything
(:func:`lmi_ptc.solver.check_sdp_memory`, docs/conventions.md §6)."""

from .._validation import memory_limit
from ..solver import check_sdp_memory, sdp_memory, svec_size

__all__ = ["EIGENBASIS_HINT", "stability_cones", "gevp_cones", "check_stability_memory",
           "check_gevp_memory", "check_piece_memory"]

#: What fits when a robust LMI does not: the eigenbasis form.
EIGENBASIS_HINT = ('use method="eigenbasis" (one (2n+1)-sized LMI per distinct eigenvalue of Lbar, '
                   'exact for a uniform delta_theta box)')


def stability_cones(size, m, method):
    """``(cones, variables)`` of the quadratic-stability SDP
    (:class:`~lmi_ptc.robust.forms.QuadraticStabilityLmi`, P of ``size``, m uncertain
    followers), for :func:`lmi_ptc.solver.sdp_memory`."""
    if method == "vertices":
        return ((size, 2 ** m),), svec_size(size)
    return ((size + m, 1),), svec_size(size) + m


def gevp_cones(nN, m, method, model):
    """``(cones, variables)`` of the robust decay SDP (:class:`~lmi_ptc.robust.forms.GevpLmi`):
    ``P >= I`` (two nN-sized blocks for (33), one 2nN-sized for the real loop) and, per vertex or
    once for the S-procedure, the LMI and its positivity condition."""
    cones, n_var = (((nN, 2),), 2 * svec_size(nN)) if model == "paper" else \
        (((2 * nN, 1),), svec_size(2 * nN))
    if method == "vertices":
        return cones + ((2 * nN, 2 * 2 ** m),), n_var
    return cones + ((2 * nN + m, 2),), n_var + m


def _check(what, sizes, method):
    """Refuse a robust LMI beyond the budget; the error names the S-procedure when the vertex
    form does not fit and it does, the eigenbasis form otherwise."""
    instead = EIGENBASIS_HINT
    if method == "vertices" and sdp_memory(*sizes("s-procedure")) <= memory_limit()[0]:
        instead = 'use method="s-procedure" (one LMI instead of one per vertex)'
    check_sdp_memory(what, *sizes(method), instead)


def _form(method, m, size, name, lmis=""):
    if method == "vertices":
        return f"vertices: {lmis}2^{m} LMIs of size {name} = {size}"
    return f"S-procedure, size {name} + m = {size + m}"


def check_stability_memory(model, method, size, m):
    """Refuse the quadratic-stability SDP of ``model`` beyond the memory budget.

    Raises
    ------
    MemoryBudgetError
        Naming the LMI, its sizes, the estimate, the budget and the form that fits.
    """
    what = ("the etahat block's quadratic-stability LMI of (33)" if model == "paper" else
            "the real loop's quadratic-stability LMI")
    name = "nN" if model == "paper" else "2nN"
    _check(f"{what} ({_form(method, m, size, name)})",
           lambda meth: stability_cones(size, m, meth), method)


def check_gevp_memory(model, method, nN, m):
    """Refuse the robust decay SDP of ``model`` at fixed b beyond the memory budget.

    Raises
    ------
    MemoryBudgetError
        Naming the LMI, its sizes, the estimate, the budget and the form that fits.
    """
    what = ("the robust decay LMI of (33)" if model == "paper" else
            "the real loop's robust decay LMI")
    _check(f"{what} ({_form(method, m, 2 * nN, '2nN', '2 x ')})",
           lambda meth: gevp_cones(nN, m, meth, model), method)


def check_piece_memory(kind, n, model):
    """Refuse the SDP of one piece of the eigenbasis method (:mod:`lmi_ptc.robust.spectral`)
    beyond the memory budget: ``kind = "stability"`` (two (q n + 1)-sized LMIs, q = 2 for the
    real loop, 1 for (33)'s etahat block) or ``"decay"`` (``P >= W`` at both ends and four
    (2n + 1)-sized LMIs); an affine piece's block at its lower end and its change (one
    coordinate fewer; (33)'s P0t change whole). Only a very large agent order n reaches it;
    nothing smaller would fit.

    Raises
    ------
    MemoryBudgetError
    """
    if kind == "stability":
        size = (2 if model == "real" else 1) * n
        cones, n_var = ((size + 1, 2),), svec_size(size) + svec_size(size - 1) + 1
    elif model == "paper":
        cones = ((n, 4), (2 * n + 1, 4))
        n_var = 3 * svec_size(n) + svec_size(n - 1) + 1
    else:
        cones = ((2 * n, 2), (2 * n + 1, 4))
        n_var = svec_size(2 * n) + svec_size(2 * n - 1) + 1
    check_sdp_memory(f"an eigenbasis piece's {kind} LMI (n = {n}, model {model})", cones, n_var,
                     "the eigenbasis blocks are the smallest form of the robust LMI: lower n or "
                     "raise lmi_ptc.tolerances.DENSE_MEMORY_MAX_BYTES")
