"""Flexible rotors from ROSS: the way back (ROSS's bearing element, its synchronous response),
the closed loop's synchronous response in state space and the comparison figure.

See :mod:`mancal.interop.ross` for the model and its conventions.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla
from matplotlib.figure import Figure

from mancal.errors import ArgumentError
from mancal.interop.ross_plant import MU0_ROSS, BearingCoefficients, import_ross, lateral_dofs, second_order_system
from mancal.loop.elements import VoltageAmplifierSpec

__all__ = ["to_ross_bearing", "synchronous_response", "ross_synchronous_response", "rotor_at_table_frequency",
           "channel_controller", "comparison_figure"]


def _ross_electromagnet(bearing: BearingCoefficients, gap: float, pole_area: float, alpha: float) -> dict:
    """ROSS MagneticBearingElement parameters whose ``ks``, ``ki`` equal the bearing's derived ones."""
    Ks, Ki = bearing.stiffness, bearing.current_gain
    if Ki.shape != (2, 2) or abs(Ks[0, 1]) > 1e-9 * abs(Ks[0, 0]) or abs(Ks[0, 0] - Ks[1, 1]) > 1e-9 * abs(Ks[0, 0]) \
            or abs(Ki[0, 1]) > 1e-9 * abs(Ki[0, 0]) or abs(Ki[0, 0] - Ki[1, 1]) > 1e-9 * abs(Ki[0, 0]):
        raise ArgumentError(f"bearing at node {bearing.node}: ROSS's MagneticBearingElement is isotropic with one "
                            "input per axis; this bearing's coefficients are not (diag(k_s, k_s), diag(k_i, k_i))")
    k_s, k_i = float(Ks[0, 0]), float(Ki[0, 0])
    if not (k_s > 0 and k_i > 0):
        raise ArgumentError(f"bearing at node {bearing.node}: needs k_s > 0 (destabilizing) and k_i > 0, "
                            f"got {k_s:.4g} N/m, {k_i:.4g} N/A")
    # ROSS: ks = -mu0 nw^2 ag i0^2 cos(a) / g0^3, ki = mu0 nw^2 ag i0 cos(a) / g0^2, so
    # ks/ki = -i0/g0 fixes i0, then nw from ki.
    i0 = gap * k_s / k_i
    nw = math.sqrt(k_i * gap**2 / (MU0_ROSS * pole_area * i0 * math.cos(alpha)))
    return {"g0": gap, "i0": i0, "ag": pole_area, "nw": nw, "alpha": alpha}


def to_ross_bearing(bearing: BearingCoefficients, controller, frequency, *, gap: float = 5e-4,
                    pole_area: float = 8e-4, alpha: float = math.pi / 8, tag: str | None = None):
    """A ROSS ``MagneticBearingElement`` for a mancal bearing and a collocated SISO controller.

    Parameters
    ----------
    bearing : BearingCoefficients
        Isotropic (``diag(k_s, k_s)``, ``diag(k_i, k_i)``).
    controller : control.TransferFunction or control.StateSpace
        Mancal's SISO controller ``K(s)`` from the bearing node's displacement (m) to the
        current command (A), ``u = K(s) y``, applied to both axes. ROSS gets ``C(s) = -K(s)``.
    frequency : array_like, shape (N,)
        Frequencies (rad/s) at which ROSS tabulates the equivalent coefficients. ROSS reads the
        table back through ``scipy.interpolate.UnivariateSpline`` with its default smoothing
        (``s = N``: a squared residual of order one *absolute* per point, i.e. about 1 N s/m on
        damping coefficients of 1e3 N s/m), so the table must be dense where the coefficients
        vary: a few hundred to a thousand points over the band of interest.
    gap, pole_area, alpha : float
        The electromagnet's gap (m), pole area (m^2) and pole angle (rad); only the turns and
        the bias are then chosen (:func:`_ross_electromagnet`) so that ROSS's ``k_s`` and
        ``k_i`` equal the bearing's.
    tag : str, optional

    Returns
    -------
    ross.MagneticBearingElement
        With ``sensors_axis_rotation = 0`` (mancal's axes), ``k_amp = k_sense = 1``.

    Examples
    --------
    >>> import numpy as np, control
    >>> from mancal.interop.ross import BearingCoefficients, to_ross_bearing
    >>> b = BearingCoefficients(2, np.diag([1e6, 1e6]), np.diag([200.0, 200.0]))
    >>> K = control.tf([-2e-2 * 1e4, -1e4 * 1e4], [1.0, 1e4])        # a lead, A/m
    >>> amb = to_ross_bearing(b, K, np.linspace(1.0, 1000.0, 5))
    >>> round(float(amb.ks) / -1e6, 9), round(float(amb.ki) / 200.0, 9)
    (1.0, 1.0)
    """
    import control

    MagneticBearingElement = import_ross().MagneticBearingElement

    if isinstance(controller, control.StateSpace):
        controller = control.ss2tf(controller)
    if not isinstance(controller, control.TransferFunction) or controller.ninputs != 1 or controller.noutputs != 1:
        raise ArgumentError("controller must be a SISO control.TransferFunction or StateSpace")
    freq = np.asarray(frequency, dtype=float).reshape(-1)
    if freq.size < 2 or np.any(freq <= 0) or not np.all(np.isfinite(freq)):
        raise ArgumentError("frequency must hold at least two positive frequencies (rad/s)")
    em = _ross_electromagnet(bearing, gap, pole_area, alpha)
    return MagneticBearingElement(n=int(bearing.node), frequency=list(freq), controller_transfer_function=-controller,
                                  k_amp=1.0, k_sense=1.0, sensors_axis_rotation=0.0,
                                  tag=tag or f"AMB{bearing.node}", **em)


def synchronous_response(plant_matrices: dict, controllers: Sequence[Any], rotor, frequency, force_node: int,
                         response_node: int, *, force_axis: int = 0, response_axis: int = 0) -> np.ndarray:
    """Mancal's synchronous closed-loop response ``x_out / f_x,in`` (m/N) at each frequency.

    The rotor spins at the excitation frequency (as in ROSS's ``run_freq_response``); the
    loop is the full-order lateral plant with each bearing's collocated SISO controller on its
    x and y readings, built as one state-space closed loop and solved at ``j w``.

    Parameters
    ----------
    plant_matrices : dict
        :attr:`FlexiblePlant.matrices` of a plant (its ``D`` is rebuilt at each speed).
    controllers : sequence of control.StateSpace or TransferFunction
        One SISO ``K(s)`` per bearing, in the plant's bearing order.
    rotor : ross.Rotor
        The same rotor (for ``C`` and ``G``).
    frequency : array_like, shape (N,)
        rad/s.
    force_node, response_node : int
        Nodes of the x-force input and the x-displacement output.
    force_axis, response_axis : int
        0 (default) for ``x``, 1 for ``y``: the force's and the displacement's direction.

    Returns
    -------
    ndarray, complex, shape (N,)

    Examples
    --------
    See ``tests/test_ross.py``: the response agrees with ROSS's ``run_freq_response`` to 1e-8.
    """
    import control

    mt = plant_matrices
    lat = lateral_dofs(rotor)
    M, K_t, B_f, Ki = mt["M"], mt["K_t"], mt["B_f"], mt["K_i"]
    N = M.shape[0]
    nb = B_f.shape[1] // 2
    if len(controllers) != nb:
        raise ArgumentError(f"give one controller per bearing ({nb}), got {len(controllers)}")
    # One realization per channel, ordered like the inputs: the x of every bearing, then the y.
    ss_list = [control.ss(c) for c in controllers]
    blocks = ss_list + ss_list
    nks = [b.nstates for b in blocks]
    Ak = sla.block_diag(*[np.asarray(b.A) for b in blocks]) if sum(nks) else np.zeros((0, 0))
    Bk = sla.block_diag(*[np.asarray(b.B).reshape(b.nstates, 1) for b in blocks]) if sum(nks) else np.zeros((0, 2 * nb))
    Ck = sla.block_diag(*[np.asarray(b.C).reshape(1, b.nstates) for b in blocks]) if sum(nks) else np.zeros((2 * nb, 0))
    Dk = np.diag([float(np.asarray(b.D).ravel()[0]) for b in blocks])
    if Ki.shape != (2 * nb, 2 * nb):
        raise ArgumentError("synchronous_response needs one input per bearing axis (a diagonal current gain)")
    Sel = B_f.T                                          # bearing readings (collocated)
    fin = np.zeros(N)
    fin[4 * force_node + force_axis] = 1.0
    out = np.zeros(N)
    out[4 * response_node + response_axis] = 1.0
    C_full, G_full = np.asarray(rotor.C(0.0)), np.asarray(rotor.G())
    Cl, Gl = C_full[np.ix_(lat, lat)], G_full[np.ix_(lat, lat)]
    nk = Ak.shape[0]
    res = np.empty(len(frequency), dtype=complex)
    for i, w in enumerate(np.asarray(frequency, dtype=float)):
        D = Cl + w * Gl
        A, B = second_order_system(M, D, K_t, B_f @ Ki)
        # u = Ck z + Dk y, z' = Ak z + Bk y, y = Sel q
        n = 2 * N
        Acl = np.zeros((n + nk, n + nk))
        Acl[:n, :n] = A + B @ Dk @ np.hstack([Sel, np.zeros_like(Sel)])
        Acl[:n, n:] = B @ Ck
        Acl[n:, :n] = Bk @ np.hstack([Sel, np.zeros_like(Sel)])
        Acl[n:, n:] = Ak
        Bd = np.concatenate([np.zeros(N), np.linalg.solve(M, fin), np.zeros(nk)])
        Cd = np.concatenate([out, np.zeros(N + nk)])
        res[i] = Cd @ np.linalg.solve(1j * w * np.eye(n + nk) - Acl, Bd)
    return res


def ross_synchronous_response(rotor, ambs: Sequence[Any], frequency, force_node: int, response_node: int, *,
                              tabulated: bool = False) -> np.ndarray:
    """ROSS's own synchronous response of the rotor with ``ambs`` (``x_out / f_x,in``, m/N).

    Parameters
    ----------
    rotor : ross.Rotor
        Free-free shaft and disks.
    ambs : sequence of ross.MagneticBearingElement
        From :func:`to_ross_bearing`; ``frequency`` must be among their table frequencies.
    frequency : array_like, shape (N,)
        rad/s.
    force_node, response_node : int
    tabulated : bool
        ``True``: ``Rotor.run_freq_response`` on the rotor with the AMB elements as they are,
        i.e. with ROSS's smoothing-spline reading of their tables (see :func:`to_ross_bearing`).
        ``False`` (default): at each frequency, ROSS's ``Rotor.transfer_matrix`` of the rotor
        with the AMB's *tabulated* coefficients at that frequency as constant bearing
        coefficients, which is ROSS's computation without its table interpolation.

    Returns
    -------
    ndarray, complex, shape (N,)

    Examples
    --------
    See ``tests/test_ross.py``.
    """
    rs = import_ross()
    freq = np.asarray(frequency, dtype=float)
    if tabulated:
        full = rs.Rotor(rotor.shaft_elements, rotor.disk_elements, list(rotor.bearing_elements) + list(ambs))
        fr = full.run_freq_response(speed_range=freq)
        nd = int(full.number_dof)
        return np.asarray(fr.freq_resp)[nd * response_node, nd * force_node, :]
    out = np.empty(freq.size, dtype=complex)
    for i, w in enumerate(freq):
        full = rotor_at_table_frequency(rotor, ambs, w)
        nd = int(full.number_dof)
        out[i] = np.asarray(full.transfer_matrix(speed=w))[nd * response_node, nd * force_node]
    return out


def rotor_at_table_frequency(rotor, ambs: Sequence[Any], w: float):
    """The ROSS rotor with each AMB replaced by a constant ``BearingElement`` of its coefficients at ``w``.

    ROSS's own computation without the smoothing-spline reading of the AMB tables (see
    :func:`to_ross_bearing`); ``w`` (rad/s) must be one of the tables' frequencies.

    Raises
    ------
    ArgumentError
        ``w`` is not a table frequency of an AMB.

    Examples
    --------
    See ``tests/test_ross.py``.
    """
    rs = import_ross()
    elements = []
    for amb in ambs:
        table = np.asarray(amb.frequency, dtype=float)
        j = int(np.argmin(np.abs(table - w)))
        if not math.isclose(table[j], w, rel_tol=1e-12, abs_tol=0.0):
            raise ArgumentError(f"frequency {w:.6g} rad/s is not a table frequency of {amb.tag}")
        coef = {key: float(np.asarray(getattr(amb, key))[j])
                for key in ("kxx", "kxy", "kyx", "kyy", "cxx", "cxy", "cyx", "cyy")}
        elements.append(rs.BearingElement(n=amb.n, tag=amb.tag, **coef))
    return rs.Rotor(rotor.shaft_elements, rotor.disk_elements, list(rotor.bearing_elements) + elements)


def _structural_minimal(siso):
    """Drop the states not reachable from the input or not reaching the output (sparsity graph).

    Exact for decentralized controllers, whose other channels' states are structurally
    disconnected from this channel (python-control's ``minreal`` needs slycot).
    """
    import control

    A, B, C, D = (np.asarray(siso.A), np.asarray(siso.B), np.asarray(siso.C), np.asarray(siso.D))
    n = A.shape[0]
    adj = A != 0
    reach = set(np.nonzero(B[:, 0] != 0)[0])
    frontier = list(reach)
    while frontier:
        j = frontier.pop()
        for i in np.nonzero(adj[:, j])[0]:
            if i not in reach:
                reach.add(int(i))
                frontier.append(int(i))
    observe = set(np.nonzero(C[0] != 0)[0])
    frontier = list(observe)
    while frontier:
        i = frontier.pop()
        for j in np.nonzero(adj[i])[0]:
            if j not in observe:
                observe.add(int(j))
                frontier.append(int(j))
    keep = sorted(reach & observe)
    if len(keep) == n:
        return siso
    if not keep:
        return control.ss([], [], [], D)
    return control.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D)


def channel_controller(controller, channel: int = 0, *, include_loop: bool = True):
    """One channel's SISO controller, a minimal state-space model, with the loop's analog elements.

    Parameters
    ----------
    controller : mancal.loop.controller.Controller
        A decentralized controller.
    channel : int
        Input and output index of the diagonal channel.
    include_loop : bool
        Put the amplifier and sensor of ``controller.loop`` in series (ROSS's element has only
        static amplifier and sensor gains). The amplifier is the first-order current source;
        a voltage amplifier (a PI loop on the coil, whose back-EMF couples it to the rotor's
        motion) has no such SISO equivalent and is refused.

    Returns
    -------
    control.StateSpace
        From the displacement (m) to the coil current (A). Kept in state space: the
        transfer-function form of the series connection has coefficients up to ``1e28`` and
        loses the resonances to cancellation; convert with ``control.ss2tf`` only for ROSS.

    Raises
    ------
    ArgumentError
        ``channel`` out of range; ``include_loop`` with a voltage amplifier in ``controller.loop``.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import filtered_pd
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.interop.ross import channel_controller
    >>> par = filtered_pd(2, 2, tau=1e-4)
    >>> c = controller_from_parametrization(par, [-1e4, -20.0, -1e4, -20.0])
    >>> channel_controller(c, 0).nstates        # derivative filter, amplifier, sensor
    3
    """
    import control

    if include_loop and isinstance(controller.loop.amplifier, VoltageAmplifierSpec):
        # its current loop sees the coil's L, R and the back-EMF of the rotor's velocity: a
        # series first-order block would drop that coupling without a word
        raise ArgumentError("the controller's loop has a voltage amplifier (loop.amplifier.kind = \"voltage\"): "
                            "the ROSS element takes a first-order current amplifier in series, which a PI current "
                            "loop on the coil (with its back-EMF) is not; use a current amplifier, or "
                            "include_loop=False for the controller alone")
    ss = controller.to_statespace()
    if not 0 <= channel < min(ss.ninputs, ss.noutputs):
        raise ArgumentError(f"channel must be in 0..{min(ss.ninputs, ss.noutputs) - 1}, got {channel}")
    siso = _structural_minimal(ss[channel, channel])
    if include_loop:
        amp, sen = controller.loop.amplifier, controller.loop.sensor
        wa, ws = -amp.pole, -sen.pole
        siso = control.series(control.ss([[-ws]], [[ws]], [[sen.gain]], [[0.0]]), siso,
                              control.ss([[-wa]], [[wa]], [[amp.gain]], [[0.0]]))
    return siso


def comparison_figure(frequency, mancal_response, ross_response, *, title: str = ""):
    """Bode magnitude and phase of mancal's and ROSS's responses, one figure.

    Parameters
    ----------
    frequency : array_like, shape (N,)
        rad/s.
    mancal_response, ross_response : array_like, complex, shape (N,)
    title : str

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.interop.ross import comparison_figure
    >>> w = np.linspace(1, 100, 5)
    >>> fig = comparison_figure(w, 1 / (1j * w + 1), 1 / (1j * w + 1))
    >>> len(fig.axes)
    2
    """

    f = np.asarray(frequency, dtype=float) / (2 * math.pi)
    Hm, Hr = np.asarray(mancal_response), np.asarray(ross_response)
    fig = Figure(figsize=(7.0, 5.0))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogy(f, np.abs(Hm), "-", label="mancal (state space)")
    ax1.semilogy(f, np.abs(Hr), "--", label="ROSS (Rotor.transfer_matrix, its AMB coefficients)")
    ax1.set_ylabel("|x / f| (m/N)")
    ax1.legend()
    ax2.plot(f, np.degrees(np.angle(Hm)), "-")
    ax2.plot(f, np.degrees(np.angle(Hr)), "--")
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency = rotor speed (Hz)")
    rel = float(np.max(np.abs(Hm - Hr) / np.abs(Hr)))
    fig.suptitle((title + "\n" if title else "") + f"largest relative difference {rel:.2e}")
    return fig
