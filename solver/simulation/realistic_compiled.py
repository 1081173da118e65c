"""The compiled sample function of the realistic loop on the nonlinear model.

One sample interval of the loop (controller update, delay line, clipped reference, then
``steps`` fixed steps of the ``DOP853`` tableau on the mechanical states with the amplifier
and sensor advanced exactly; see :mod:`mancal.simulation.fast_realistic`) is a CasADi
function (:func:`build_sample_function`). :func:`compile_sample_function` writes it out as C
(``casadi.CodeGenerator``) with a small driver that loops over the samples and the batch,
compiles it with the system's C compiler (``-O1``, a few seconds) and loads it through
``ctypes``; :func:`run_virtual_machine` runs the same function in CasADi's virtual machine
where there is no compiler.

With a voltage amplifier (:class:`mancal.loop.elements.VoltageAmplifierSpec`) the coil
currents and PI integrators are no exponential over a step: they join the mechanical states
in the ``DOP853`` stages (``L i' = v - R i - k_e z_b'``, ``v`` clipped to the bus headroom,
back-calculation anti-windup: :meth:`mancal.loop.plant.CoilFigures.rates`), the sensor stays
exact over the quintic Hermite interpolant of ``C_p x`` and the output points inside a step
take the cubic Hermite interpolant of the currents and integrators.

Examples
--------
>>> from mancal.simulation.realistic_compiled import c_compiler
>>> c_compiler() is None or c_compiler().startswith("/")
True
"""
from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mancal.errors import ArgumentError, ResourceError
from mancal.simulation.closed_loop import require_plant

__all__ = ["CompiledRun", "build_plant_interval", "build_sample_function", "compile_sample_function",
           "run_virtual_machine", "c_compiler"]

#: Optimization of the compiled sample function (-O1: a third of -O2's compile time, same speed here).
_CFLAGS = "-O1"

# The driver: samples after samples, trajectories after trajectories, in C. Appended to CasADi's
# generated source of ``mancal_realistic_sample`` (arguments w, t, nu; results w+, points, u, v).
_DRIVER = r"""
#include <stdlib.h>
#include <string.h>
int mancal_realistic_run(const casadi_real* w0, const casadi_real* t, const casadi_real* nu,
                         long long K, long long B, long long nw, long long npts, long long m, long long q,
                         casadi_real* pts, casadi_real* U, casadi_real* V) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  long long b, k;
  int flag = 0;
  const casadi_real** arg; casadi_real** res; casadi_int* iw; casadi_real* w; casadi_real *wa, *wb, *sw;
  mancal_realistic_sample_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  if (sz_arg < 3) sz_arg = 3;
  if (sz_res < 4) sz_res = 4;
  arg = (const casadi_real**) malloc(sizeof(casadi_real*) * sz_arg);
  res = (casadi_real**) malloc(sizeof(casadi_real*) * sz_res);
  iw = (casadi_int*) malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
  w = (casadi_real*) malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
  wa = (casadi_real*) malloc(sizeof(casadi_real) * nw);
  wb = (casadi_real*) malloc(sizeof(casadi_real) * nw);
  if (!arg || !res || !iw || !w || !wa || !wb) { flag = -1; goto done; }
  for (b = 0; b < B; ++b) {
    memcpy(wa, w0 + b * nw, sizeof(casadi_real) * nw);
    for (k = 0; k < K; ++k) {
      arg[0] = wa; arg[1] = t + k; arg[2] = nu + k * q;
      res[0] = wb; res[1] = pts + (b * K + k) * npts; res[2] = U + (b * K + k) * m; res[3] = V + (b * K + k) * m;
      if (mancal_realistic_sample(arg, res, iw, w, 0)) { flag = 1; goto done; }
      sw = wa; wa = wb; wb = sw;
    }
  }
done:
  free(arg); free(res); free(iw); free(w); free(wa); free(wb);
  return flag;
}
"""

@dataclass(frozen=True, eq=False)
class CompiledRun:
    """The compiled driver ``run(w0, t, nu, K, B, nw, npts, m, q, pts, U, V) -> flag`` and what keeps
    it loaded (the library and, without a cache directory, its temporary folder)."""

    run: Any
    library: Any
    folder: Any = None

    def __call__(self, *args: Any) -> int:
        """Call the driver (arguments as the C function ``mancal_realistic_run``)."""
        return int(self.run(*args))


def c_compiler() -> str | None:
    """The first C compiler on ``PATH`` (``gcc``, ``cc``, ``clang``), or ``None``.

    Returns
    -------
    str or None
        The compiler's path; ``None`` when none is found.

    Examples
    --------
    >>> from mancal.simulation.realistic_compiled import c_compiler
    >>> isinstance(c_compiler(), (str, type(None)))
    True
    """
    for name in ("gcc", "cc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _hermite_weights(ws: float, h: float, per: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per output fraction of an integration step: the quintic Hermite basis values and the
    weights of the exact sensor step over the interpolant (below)."""
    # the quintic Hermite basis on [0, 1] from p(0), p'(0), p''(0), p(1), p'(1), p''(1) (monomial
    # coefficients), and for each output fraction theta of a step: the basis values (x between the step
    # ends) and the weights of the exact sensor step over the interpolant of C_p x,
    # int_0^{theta h} w_s exp(-w_s (theta h - tau)) H_j(tau / h) dtau, by 40-point Gauss-Legendre
    e = np.arange(6.0)
    cond = np.zeros((6, 6))
    cond[0, 0], cond[1, 1], cond[2, 2] = 1.0, 1.0, 2.0
    cond[3], cond[4], cond[5] = 1.0, e, e * (e - 1.0)
    basis = np.linalg.inv(cond)
    gx, gw = np.polynomial.legendre.leggauss(40)
    thetas = [(k + 1) / per for k in range(per)]
    hermite, sensor = [], []
    for th in thetas:
        sig, wq = th * (gx + 1.0) / 2.0, th * gw / 2.0
        kernel = ws * h * np.exp(-ws * h * (th - sig))
        sensor.append(np.array([np.sum(wq * kernel * sig ** k) for k in range(6)]) @ basis)
        hermite.append(th ** e @ basis)
    return hermite, sensor


def _interval_function(rhs: Any, Cp: Any, second: Any, n: int, m: int, q: int, wa: float, ws: float,
                       gs: float, h: float, per: int) -> Any:
    """One integration step as a CasADi function (the DOP853 tableau on the mechanical states,
    the amplifier and the sensor exact)."""
    import casadi as ca
    from scipy.integrate import DOP853

    A_rk, B_rk, C_rk = DOP853.A, DOP853.B, DOP853.C
    hermite, sensor = _hermite_weights(ws, h, per)
    thetas = [(k + 1) / per for k in range(per)]
    # one integration step: (x, i, s, f, g; r, t) -> same at t + h (f = x', g = x''), and the
    # per output points [x; i; s] of the step (the last one at its end)
    x, i, s = ca.SX.sym("x", n), ca.SX.sym("i", m), ca.SX.sym("s", q)
    f, g = ca.SX.sym("f", n), ca.SX.sym("g", n)
    r, t = ca.SX.sym("r", m), ca.SX.sym("t")
    K = [f]
    for st in range(1, len(B_rk)):
        xs = x + h * sum(A_rk[st, j] * K[j] for j in range(st) if A_rk[st, j] != 0.0)
        cur = r + (i - r) * math.exp(-wa * C_rk[st] * h)
        K.append(rhs(xs, cur, t + C_rk[st] * h))
    xn = x + h * sum(B_rk[j] * K[j] for j in range(len(B_rk)) if B_rk[j] != 0.0)
    i_n = r + (i - r) * math.exp(-wa * h)
    fn = rhs(xn, i_n, t + h)
    gn = second(xn, i_n, t + h, r)
    ends = [x, h * f, h * h * g, xn, h * fn, h * h * gn]
    out = []
    for th, hw, sw in zip(thetas, hermite, sensor):
        x_th = xn if th == 1.0 else sum(hw[j] * ends[j] for j in range(6))
        i_th = r + (i - r) * math.exp(-wa * th * h)
        s_th = math.exp(-ws * th * h) * s + gs * (Cp @ sum(sw[j] * ends[j] for j in range(6)))
        out.append(ca.vertcat(x_th, i_th, s_th))
    s_n = out[-1][n + m:]
    interval = ca.Function("interval", [x, i, s, f, g, r, t], [xn, i_n, s_n, fn, gn, ca.horzcat(*out)])
    return interval


def _coil_interval_function(rhs: Any, Cp: Any, second: Any, amp: Any, n: int, m: int, q: int, ws: float,
                            gs: float, h: float, per: int) -> Any:
    """One integration step with a voltage amplifier: the DOP853 tableau on ``[x; i; xi]``, the
    sensor exact over the quintic Hermite interpolant of ``C_p x`` (the signature of
    :func:`_interval_function` with the integrators after the sensor)."""
    import casadi as ca
    from scipy.integrate import DOP853

    A_rk, B_rk, C_rk = DOP853.A, DOP853.B, DOP853.C
    hermite, sensor = _hermite_weights(ws, h, per)
    thetas = [(k + 1) / per for k in range(per)]
    x, i, s, xi = ca.SX.sym("x", n), ca.SX.sym("i", m), ca.SX.sym("s", q), ca.SX.sym("xi", m)
    f, g = ca.SX.sym("f", n), ca.SX.sym("g", n)
    r, t = ca.SX.sym("r", m), ca.SX.sym("t")

    def full(xx: Any, ii: Any, zz: Any, tt: Any) -> Any:
        return ca.vertcat(rhs(xx, ii, tt), *amp(xx, ii, zz, r))

    y = ca.vertcat(x, i, xi)
    K = [ca.vertcat(f, *amp(x, i, xi, r))]
    for st in range(1, len(B_rk)):
        ys = y + h * sum(A_rk[st, j] * K[j] for j in range(st) if A_rk[st, j] != 0.0)
        K.append(full(ys[:n], ys[n:n + m], ys[n + m:], t + C_rk[st] * h))
    yn = y + h * sum(B_rk[j] * K[j] for j in range(len(B_rk)) if B_rk[j] != 0.0)
    xn, i_n, xi_n = yn[:n], yn[n:n + m], yn[n + m:]
    fn = rhs(xn, i_n, t + h)
    gn = second(xn, i_n, xi_n, t + h, r)
    dy0, dyn = K[0][n:], full(xn, i_n, xi_n, t + h)[n:]
    ends = [x, h * f, h * h * g, xn, h * fn, h * h * gn]
    out = []
    for th, hw, sw in zip(thetas, hermite, sensor):
        x_th = xn if th == 1.0 else sum(hw[j] * ends[j] for j in range(6))
        # cubic Hermite of the currents and integrators (values and rates at the step ends)
        h00, h10 = 2 * th ** 3 - 3 * th ** 2 + 1, th ** 3 - 2 * th ** 2 + th
        h01, h11 = -2 * th ** 3 + 3 * th ** 2, th ** 3 - th ** 2
        a_th = (yn[n:] if th == 1.0 else h00 * y[n:] + h10 * h * dy0 + h01 * yn[n:] + h11 * h * dyn)
        s_th = math.exp(-ws * th * h) * s + gs * (Cp @ sum(sw[j] * ends[j] for j in range(6)))
        out.append(ca.vertcat(x_th, a_th[:m], s_th, a_th[m:]))
    s_n = out[-1][n + m:n + m + q]
    return ca.Function("interval", [x, i, s, xi, f, g, r, t], [xn, i_n, s_n, xi_n, fn, gn, ca.horzcat(*out)])


def _coil_rates(fl: Any) -> Any:
    """``(x, i, xi, r) -> (i', xi')`` of the voltage amplifier in CasADi (clipped voltage, anti-windup)."""
    import casadi as ca

    c = fl.coils
    E = None if c.emf is None else ca.DM(c.emf)

    def amp(x: Any, i: Any, xi: Any, r: Any) -> tuple[Any, Any]:
        _, di, dxi = c.rates(r, i, xi, None if E is None else ca.mtimes(E, x),
                             clip=lambda v, lo, hi: ca.fmin(ca.fmax(v, lo), hi), lift=ca.DM)
        return di, dxi

    return amp


def _forced(rhs: Any, forcing: Any) -> Any:
    """``(x, i, t) -> rhs(x, i, t) + G [cos Omega t, sin Omega t]``: an unbalance's forcing as an
    explicit function of the time (``rhs`` itself without one)."""
    if forcing is None:
        return rhs
    import casadi as ca

    G, om = ca.DM(forcing.input_matrix()), float(forcing.omega)
    return lambda x, i, t: rhs(x, i, t) + ca.mtimes(G, ca.vertcat(ca.cos(om * t), ca.sin(om * t)))


def build_plant_interval(fl: Any) -> Any:
    """One sample interval of the plant alone (mechanics, amplifiers, sensors) as a CasADi function.

    The continuous part of :func:`build_sample_function`, which calls it: ``(xp, t, r) ->
    points``, from the plant state ``xp = [x; i; s]`` (``[x; i; s; xi]`` with a voltage
    amplifier) at the sample instant ``t`` under the held, clipped current reference ``r``
    (A), ``steps`` fixed ``DOP853`` steps with the amplifier and sensor exact. A controller
    outside CasADi (the compiled C of :mod:`mancal.embedded`) closes the loop around it.

    Parameters
    ----------
    fl : mancal.simulation.fast_realistic.FastRealisticLoop
        The prepared loop (system, plant, substeps, steps, and the synchronous forcing of an
        unbalance, added to ``x'`` as a function of ``t``).

    Returns
    -------
    casadi.Function
        ``mancal_plant_interval``; ``points`` shape (N, substeps): the output points of the
        interval, the last one at its end (the next sample's plant state).

    Examples
    --------
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import FastRealisticLoop
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> f = build_plant_interval(FastRealisticLoop("prototype", ctl, model="lti"))
    >>> f.name(), f.size_in(0), f.size_out(0)
    ('mancal_plant_interval', (16, 1), (16, 4))
    """
    import casadi as ca

    rhs = _forced(require_plant(fl.system, "the nonlinear model").casadi("rhs"), fl.forcing)  # (x, i, t) -> x'
    n, m, q, N = fl.n, fl.m, fl.q, fl.N
    loop = fl.controller.loop
    wa, ws, gs = -loop.amplifier.pole, -loop.sensor.pole, loop.sensor.gain
    sub, steps = fl.substeps, fl.steps
    per = sub // steps                         # output points per integration step
    h = fl.Ts / steps
    Cp = ca.DM(fl.plant.positions)
    coils = fl.coils
    xa, ia, ra, ta = ca.SX.sym("x", n), ca.SX.sym("i", m), ca.SX.sym("r", m), ca.SX.sym("t")
    fa = rhs(xa, ia, ta)
    na = N - n - m - q                         # the voltage amplifier's integrators (0 without one)
    if coils is None:
        # x'' along the solution, by forward AD: f_x f + f_i i' + f_t with i' = w_a (r - i)
        second = ca.Function("second", [xa, ia, ta, ra],
                             [ca.jtimes(fa, ca.vertcat(xa, ia, ta), ca.vertcat(fa, wa * (ra - ia), 1))])
        interval = _interval_function(rhs, Cp, second, n, m, q, wa, ws, gs, h, per)
        chain = interval.mapaccum("chain", steps, 5)
    else:
        amp = _coil_rates(fl)
        za = ca.SX.sym("xi", m)
        di_a = amp(xa, ia, za, ra)[0]
        second = ca.Function("second", [xa, ia, za, ta, ra],
                             [ca.jtimes(fa, ca.vertcat(xa, ia, ta), ca.vertcat(fa, di_a, 1))])
        interval = _coil_interval_function(rhs, Cp, second, amp, n, m, q, ws, gs, h, per)
        chain = interval.mapaccum("chain", steps, 6)

    xp, tk, rk = ca.MX.sym("xp", N), ca.MX.sym("t"), ca.MX.sym("r", m)
    xk, ik, sk, zk = xp[:n], xp[n:n + m], xp[n + m:n + m + q], xp[n + m + q:]
    f0 = rhs(xk, ik, tk)
    times = tk + h * ca.DM(np.arange(steps)).T
    if na:
        g0 = second(xk, ik, zk, tk, rk)
        pts = chain(xk, ik, sk, zk, f0, g0, ca.repmat(rk, 1, steps), times)[6]
    else:
        g0 = second(xk, ik, tk, rk)
        pts = chain(xk, ik, sk, f0, g0, ca.repmat(rk, 1, steps), times)[5]
    return ca.Function("mancal_plant_interval", [xp, tk, rk], [pts])


def build_sample_function(fl: Any) -> Any:
    """One sample of the loop as a CasADi function ``(w, t, nu) -> (w+, points, u, v)``.

    Parameters
    ----------
    fl : mancal.simulation.fast_realistic.FastRealisticLoop
        The prepared loop (system, plant, controller, substeps, steps).

    Returns
    -------
    casadi.Function
        ``w = [x; i; s; z; delay line]`` (``[x; i; s; xi; z; delay line]`` with a voltage
        amplifier); ``points`` the ``substeps`` output points ``[x; i; s]`` (``[x; i; s; xi]``)
        (columns); ``nu`` the sensor noise of the sample.

    Examples
    --------
    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import FastRealisticLoop
    >>> from mancal.simulation.realistic_compiled import build_sample_function
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> f = build_sample_function(FastRealisticLoop("prototype", ctl, model="lti"))
    >>> f.name(), f.size_out(1)
    ('mancal_realistic_sample', (16, 4))
    """
    import casadi as ca

    plant = build_plant_interval(fl)
    m, q, N = fl.m, fl.q, fl.N
    dc, d = fl.dc, fl.delay
    nk = dc.nk

    # the sample: read, compute, shift the delay line, clip, integrate (MX: the interval is called)
    w = ca.MX.sym("w", N + nk + d * m)
    tk, nu = ca.MX.sym("t"), ca.MX.sym("nu", q)
    n = fl.n
    sk = w[n + m:n + m + q]
    z, line = w[N:N + nk], w[N + nk:]
    yk = sk + nu
    v = ca.mtimes(ca.DM(dc.C), z) + ca.mtimes(ca.DM(dc.D), yk)
    zn = ca.mtimes(ca.DM(dc.A), z) + ca.mtimes(ca.DM(dc.B), yk)
    if d:
        u, line_n = line[:m], ca.vertcat(line[m:], v)
    else:
        u, line_n = v, line
    rk = fl.ga * u
    if fl.Imax is not None:
        rk = ca.fmin(ca.fmax(rk, -fl.Imax), fl.Imax)
    pts = plant(w[:N], tk, rk)
    w_next = ca.vertcat(pts[:, -1], zn, line_n)
    return ca.Function("mancal_realistic_sample", [w, tk, nu], [w_next, pts, u, v])


def compile_sample_function(step: Any, cc: str, cache_dir: str | os.PathLike | None) -> CompiledRun:
    """The C source of the sample function plus a driver loop over samples and batch, compiled and
    loaded with ctypes (the driver reads and writes NumPy buffers: no copies, no per-call overhead).

    Parameters
    ----------
    step : casadi.Function
        :func:`build_sample_function`.
    cc : str
        The C compiler (:func:`c_compiler`).
    cache_dir : path or None
        Where the library is kept (keyed by a hash of its source); ``None``: a private
        temporary directory that lives as long as the returned object.

    Returns
    -------
    CompiledRun
        The loaded driver ``mancal_realistic_run`` and what keeps it loaded.

    Raises
    ------
    ResourceError
        The compilation failed.
    ArgumentError
        ``cache_dir`` cannot be created.

    Examples
    --------
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import FastRealisticLoop
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> step = build_sample_function(FastRealisticLoop("prototype", ctl, model="lti"))
    >>> cc = c_compiler()
    >>> cc is None or isinstance(compile_sample_function(step, cc, None), CompiledRun)
    True
    """
    import casadi as ca

    cg = ca.CodeGenerator("mancal_realistic_sample.c", {"with_header": False})
    cg.add(step)
    source = cg.dump() + _DRIVER
    digest = hashlib.sha256((source + _CFLAGS).encode()).hexdigest()[:20]
    tmp = None
    if cache_dir is None:
        # no persistent state: a private directory that lives as long as the returned object
        tmp = tempfile.TemporaryDirectory(prefix="mancal-fast-realistic-")
        folder = Path(tmp.name)
    else:
        folder = Path(cache_dir)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ArgumentError(f"cache_dir {str(folder)!r} cannot be created ({exc})") from None
    lib_path = folder / f"mancal_realistic_{digest}.so"
    if not lib_path.exists():
        src = folder / f"mancal_realistic_{digest}.{os.getpid()}.c"
        src.write_text(source)
        part = folder / f"mancal_realistic_{digest}.{os.getpid()}.so"
        cmd = [cc, "-shared", "-fPIC", _CFLAGS, str(src), "-o", str(part), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise ResourceError(f"compiling the realistic-loop sample function failed ({cc}): "
                                f"{proc.stderr.strip()[:400]}")
        os.replace(part, lib_path)              # atomic: a concurrent run never loads half a file
        src.unlink(missing_ok=True)
    lib = ctypes.CDLL(str(lib_path))
    fn = lib.mancal_realistic_run
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_void_p] * 3 + [ctypes.c_longlong] * 6 + [ctypes.c_void_p] * 3
    return CompiledRun(fn, lib, tmp)          # the library stays loaded as long as the function


def run_virtual_machine(step: Any, W0: np.ndarray, times: np.ndarray, nu: np.ndarray, k_total: int, N: int, m: int,
                        sub: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run :func:`build_sample_function` in CasADi's virtual machine, in chunks of samples
    (``mapaccum`` costs time in its length): ``(points (K sub, B, N), U (K, B, m), V (K, B, m))``.

    Parameters
    ----------
    step : casadi.Function
        :func:`build_sample_function`.
    W0 : ndarray, shape (B, nw)
        The loop's initial state ``w`` of each of ``B`` trajectories.
    times : ndarray, shape (K,)
        The sample instants (s).
    nu : ndarray, shape (K, q)
        The sensor noise of each sample.
    k_total : int
        Number of samples ``K``.
    N : int
        Size of an output point ``[x; i; s]``.
    m : int
        Number of inputs.
    sub : int
        Output points per sample.

    Returns
    -------
    points : ndarray, shape (K sub, B, N)
        The output points.
    U : ndarray, shape (K, B, m)
        The held commands (A).
    V : ndarray, shape (K, B, m)
        What the controller computed.

    Examples
    --------
    The loop at rest stays at rest:

    >>> import numpy as np
    >>> from mancal.loop.augment import pd2p
    >>> from mancal.loop.controller import controller_from_parametrization
    >>> from mancal.simulation.fast_realistic import FastRealisticLoop
    >>> ctl = controller_from_parametrization(pd2p(4, 4, tau=1e-4), [-11155.7, -21.733])
    >>> fl = FastRealisticLoop("prototype", ctl, model="lti")
    >>> step = build_sample_function(fl)
    >>> nw, q = step.size_in(0)[0], step.size_in(2)[0]
    >>> pts, U, V = run_virtual_machine(step, np.zeros((1, nw)), 1e-4 * np.arange(3), np.zeros((3, q)), 3,
    ...                                 fl.N, fl.m, fl.substeps)
    >>> pts.shape, U.shape, bool(np.abs(pts).max() < 1e-12)
    ((12, 1, 16), (3, 1, 4), True)
    """
    import casadi as ca

    B = W0.shape[0]
    size = min(k_total, 256)
    fns: dict[int, Any] = {}
    pts = np.empty((k_total * sub, B, N))
    U = np.empty((k_total, B, m))
    V = np.empty((k_total, B, m))
    for b in range(B):
        w = ca.DM(W0[b])
        for k0 in range(0, k_total, size):
            k1 = min(k_total, k0 + size)
            if k1 - k0 not in fns:
                fns[k1 - k0] = step.mapaccum("chunk", k1 - k0)
            out = fns[k1 - k0](w, ca.DM(times[k0:k1]).T, ca.DM(nu[k0:k1].T))
            w = out[0][:, -1]
            pts[k0 * sub:k1 * sub, b] = np.asarray(out[1]).T
            U[k0:k1, b] = np.asarray(out[2]).T
            V[k0:k1, b] = np.asarray(out[3]).T
    return pts, U, V
