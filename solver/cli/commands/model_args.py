"""The parser of ``mancal model`` (its run: :mod:`mancal.cli.commands.model`)."""
from __future__ import annotations

import argparse

from mancal.cli.commands._flags import add_system_argument, positive_float


NAME = "model"
HELP = ("print the model (states and inputs, alpha, beta, k_p, k_i or a model package's bearing figures, A, B, "
        "open-loop eigenvalues)")
DESCRIPTION = """Print the design model x' = A x + B u of a system, naming its states and inputs.
A motor-bearing's states are x = [x_c, x_d, y_c, y_d, x_c', x_d', y_c', y_d']: horizontal
displacements (m) along x and y at the lower sensor c (height geometry.c) and the upper sensor
d (geometry.d), then their velocities (m/s); its inputs u = [a.u_x, b.u_x, a.u_y, b.u_y]: control
currents (A) along x and y of the lower bearing a and the upper bearing b. A matrix system's
states are named by its file ([signals] table), else q1..qp, q1'..qp' (second-order) or
x1..xn (state-space). A generated model package (--system DIR, from mancal derive --topology
FILE --out DIR) names its states and inputs in its manifest, and prints per bearing, at the
centre and bias: stiffness df/dq (2x2, N/m), current_gain df/du (N/A), inductance (H),
flux_density per pole (T), bias_force (N), load_capacity (N: the largest force in the weakest
direction with every pole at |B| <= B_sat), and the package's parameters by name (SI). A bias
whose flux density exceeds B_sat is refused, naming the bearing and the pole (exit 2). A package
whose machine states gravity or bearing loads is linearised at its loaded operating point (A, B
there): per bearing the operating control currents, each pole's flux density against B_sat, the
remaining load capacity in +x, -x, +y, -y (the largest extra force before a pole saturates or a
coil current reaches zero) and the stiffness and current gain there beside the centre's. Loads
beyond a bearing's capacity are refused, naming the bearing and the direction (exit 2).
A package of DC coils (written with the coil equation) also prints per input channel, at the
centre and bias, the coil figures a voltage amplifier sees: the channel's inductance L (H) and
resistance R (ohm), the electrical time constant L/R and corner R/(2 pi L), the bias drop R I_0
and the slew rate (V_bus - R I_0)/L (A/s) at the bus voltage --v-bus (default 150 V)."""
ORDER = 20


#: The bus voltage of ``mancal model``'s slew rates when ``--v-bus`` is not given (V).
DEFAULT_V_BUS = 150.0


def configure(parser: argparse.ArgumentParser) -> None:
    add_system_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout, nothing else")
    parser.add_argument("--v-bus", type=positive_float, default=None, metavar="V",
                        help=f"bus voltage (V) of the coil figures' slew rate (V_bus - R I_0)/L, for a model "
                             f"package of DC coils (default {DEFAULT_V_BUS:g} V)")
