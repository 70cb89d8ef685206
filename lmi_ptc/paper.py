"""The data of the paper's worked example (Section "Simulations"), as printed.

The bottom layer of the package: it imports nothing from lmi_ptc, so every
module may use it (:mod:`lmi_ptc.examples` builds the problem from it,
:func:`lmi_ptc.simulation.robot_manipulators` the plant). Agents are listed
0..4, leader first.
"""

__all__ = ["PAPER"]

#: The example's data, as printed in the paper (agents 0..4, leader first).
PAPER = {
    "lbar": [[2, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 2, -1], [0, 0, -1, 1]],
    "K": [8.0, 9.0],
    "G": [2.0, 2.0],
    "rho": [1.8, 0.19],
    "c1": 0.9,
    "kappa_a": 0.001,
    "t_f": 1.98,
    "delta": 0.02,
    "sensitivity_amplitudes": [0.0, 0.08, 0.09, -0.08, -0.09],
    "J": [8.5, 10.0, 10.0, 10.0, 8.5],
    "B": [1.4, 1.6, 1.6, 1.4, 1.6],
    "h": [1.0, 1.0, 0.8, 1.2, 1.2],
    "m": [1.3, 1.0, 1.3, 1.0, 1.0],
    "g": 9.8,
    # published values (strings keep their printed precision)
    "published": {
        "delta_Ac": "1", "delta_A0": "1", "c": "565.79", "b": "4.45",
        "inv_PcAg": "0.1015", "allowable": "0.1",
    },
}
