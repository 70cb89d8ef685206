"""Direct LMI feasibility: the pencil inequalities as SDPs, and the robust LMIs of (33).

=================  ======================================================================
``compare``        each pencil constant of a design against the same inequality as an SDP
                   (docs/conventions.md §5.1)
``hurwitz``        the constant-theta limit (eigenvalues only), a necessary condition
``forms``          the robust LMIs as CVXPY problems and their eigenvalue rechecks
``bisection``      the certified bisection both searches share (internal)
``sensitivity``    the largest certified delta_theta scale and the Schur design there
``gevp``           the least b of the robust decay LMI at a given box (a GEVP)
``spectral``       the eigenbasis method: one small LMI per eigenvalue (or interval of the
                   spectrum) of Lbar, exact for a uniform box (docs/conventions.md §9)
``chart``          the eigenbasis method's design chart, delta*(mu) and b*(mu)
``real_loop``      designs certified for the closed loop that runs (Theorems 3 and 4)
``gain_codesign``  gains K and G co-designed for the real loop's certified box or least b
``table``          the conservatism table
``common``         shared checks and helpers (internal)
``memory``         the robust LMIs' sizes and memory guard (internal)
=================  ======================================================================

Every robust LMI here is of an error system of :mod:`lmi_ptc.error_systems`: the
paper's (33) [1]_ (``model="paper"``, the default) or the real closed loop
(``model="real"``), built from the builders of :mod:`lmi_ptc.inequalities`; every
result says which in its ``model``. The LMIs take vertex or S-procedure form [2]_, and
every answer is rechecked with eigenvalues: only the recheck certifies. Solver failures
inside a bisection count as "not certified at this point", never as a crash
(docs/conventions.md §5.2).

References
----------
.. [1] H. Ye, C. Wen, Y. Song, "Distributed matrix pencil formulations for
   prescribed-time leader-following consensus of MASs with unknown sensor
   sensitivity": (33), (58), (59-A), (Matrix-C), (c), (47), (Matrix-b), (b),
   (52), (Matrix-K), (kappa-1), (58-1), (allowable), (42-2), (49-2), (14),
   (26), (Matrix-P), (kappa), (B).
.. [2] S. Boyd, L. El Ghaoui, E. Feron, V. Balakrishnan, *Linear Matrix
   Inequalities in System and Control Theory*, SIAM 1994: §5.1 (quadratic
   stability of polytopic and norm-bound systems), §2.3 (GEVP).
"""
from .._lazy import lazy_names

#: Where each public name lives, imported on first use (lmi_ptc._lazy).
_WHERE = {
    "LMI_AGREEMENT_RTOL": "..tolerances", "VERTEX_N_LIMIT": "..tolerances",
    "METHODS": ".common",
    "PencilLmiRow": ".compare", "compare_pencil_lmi": ".compare",
    "BisectionStep": ".forms",
    "RobustDesign": ".gevp", "min_b_gevp": ".gevp",
    "ConstantThetaLimit": ".hurwitz", "constant_theta_limit": ".hurwitz",
    "RobustPracticalDesign": ".real_loop", "design_real_loop": ".real_loop",
    "CertifiedSensitivity": ".sensitivity", "certified_delta_theta": ".sensitivity",
    "DesignChart": ".chart", "design_chart": ".chart",
    "SpectralSet": ".spectral", "spectral_set": ".spectral",
    "OBJECTIVES": ".gain_codesign", "CodesignResult": ".gain_codesign",
    "codesign": ".gain_codesign", "CodesignFront": ".gain_codesign",
    "codesign_front": ".gain_codesign",
    "PUBLISHED_BOUND": ".table", "ConservatismRow": ".table", "conservatism_table": ".table",
    "format_conservatism": ".table",
}

__all__ = [
    "LMI_AGREEMENT_RTOL",
    "VERTEX_N_LIMIT",
    "PUBLISHED_BOUND",
    "METHODS",
    "PencilLmiRow",
    "compare_pencil_lmi",
    "ConstantThetaLimit",
    "constant_theta_limit",
    "BisectionStep",
    "RobustDesign",
    "RobustPracticalDesign",
    "min_b_gevp",
    "design_real_loop",
    "CertifiedSensitivity",
    "certified_delta_theta",
    "DesignChart",
    "design_chart",
    "SpectralSet",
    "spectral_set",
    "OBJECTIVES",
    "CodesignResult",
    "codesign",
    "CodesignFront",
    "codesign_front",
    "ConservatismRow",
    "conservatism_table",
    "format_conservatism",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)
