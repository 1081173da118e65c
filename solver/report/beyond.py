"""The part of ``mancal reproduce`` that goes beyond the thesis (prototype only).

The thesis designs and simulates on the averaged LTI model [5.6] only. This section puts each
design's gain on the time-periodic model [5.4] and on the nonlinear four-pole network model,
with the physical limits (gap, bias current) watched; computes the Floquet multipliers of the
``2w`` ripple and sweeps the electrical frequency; gives the ISO 14839-3 sensitivity zones; and
the region of attraction of the nonlinear loop.

Phases: :func:`compute_beyond` (all the computation, into a :class:`BeyondResults`),
:func:`beyond_figures` (the four figures), the Markdown of each subsection (``_md_*``, every
stated result from :mod:`mancal.report.conclusions`) and :func:`beyond_merit`;
:func:`beyond_section` strings them together.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from mancal.analysis.attraction import region_of_attraction
from mancal.analysis.floquet import floquet_analysis
from mancal.analysis.floquet_sweep import floquet_sweep
from mancal.analysis.margins import stability_margins, ZONE_LIMITS
from mancal.errors import ArgumentError, NumericalError
from mancal.laws.dispatch import design
from mancal.model.evaluate import magnetics
from mancal.model.systems import load_system
from mancal.plot.attraction import plot_attraction
from mancal.plot.floquet import plot_multipliers
from mancal.plot.margins import plot_sensitivities
from mancal.plot.simulation import plot_responses
from mancal.report.conclusions import floquet_sentence, ripple_sentence, zone_sentence
from mancal.simulation.simulate import physical_limits, simulate

__all__ = ["beyond_section", "prototype_designs", "compute_beyond", "beyond_figures", "beyond_merit",
           "BeyondResults", "LQRD_X0", "CHANNELS"]

#: The initial state the thesis's prototype LQRd gains come from (SPEC 8.1.1).
LQRD_X0 = 1e-4 * np.r_[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]
#: The prototype's inputs: differential current amplitudes of bearings a, b in x and y.
CHANNELS = ("a.u_x", "b.u_x", "a.u_y", "b.u_y")
#: The sensor-displacement directions of the region-of-attraction table.
_AXES = ("x_c", "x_d", "y_c", "y_d")

_LAWS = ("lqr", "lqrd", "pd2p")
_MODELS = ("lti", "ltp", "nonlinear")


def prototype_designs(system) -> dict[str, np.ndarray]:
    """Gains of the three laws on ``system`` (LQRd from :data:`LQRD_X0`).

    Raises
    ------
    NumericalError
        A design did not converge to a stabilizing gain.
    """
    out = {}
    for law in _LAWS:
        d = design(system, law, x0=LQRD_X0 if law == "lqrd" else None)
        if not d.ok:
            raise NumericalError(f"the {law} design failed on {system.name}: {d.message}")
        out[law] = np.asarray(d.F, dtype=float)
    return out


def _fmt(v: float | None, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "inf" if v == math.inf else ("-inf" if v == -math.inf else "—")
    return format(v, spec)


@dataclass(frozen=True, eq=False)
class BeyondResults:
    """Everything the section computed, per law."""

    system: Any
    gains: dict[str, np.ndarray]
    limits: Any
    x0: np.ndarray
    t_end: float
    responses: dict[str, dict[str, Any]]
    floquet: dict[str, Any]
    sweeps: dict[str, Any]
    margins: dict[str, Any]
    attraction: dict[str, Any]
    sweep_points: int
    seconds: float


def compute_beyond(system, gains: Mapping[str, np.ndarray], *, sweep_points: int = 200,
                   attraction_iterations: int = 10, say: Callable[[str], None] = lambda msg: None) -> BeyondResults:
    """Simulations on three models, Floquet analysis and sweeps, margins, regions of attraction.

    Parameters
    ----------
    system : System
        A motor-bearing.
    gains : mapping law -> ndarray, shape (m, n)
    sweep_points : int
    attraction_iterations : int
    say : callable(str)
        Told what is being done.

    Returns
    -------
    BeyondResults
    """
    t0 = time.perf_counter()
    gains = {law: np.asarray(F, dtype=float) for law, F in gains.items()}
    limits = physical_limits(system)
    x0 = 1e-4 * np.eye(system.n)[0]
    t_end = 0.02
    say("beyond: simulating each design on the LTI, LTP and nonlinear models")
    # Contact ends a run (the network model is singular there); a current violation is recorded
    # and the response integrated on, so that the plots show what the loop does.
    responses = {law: {m: simulate(system, F, x0, t_end, model=m, limits=limits, terminal=("contact",))
                       for m in _MODELS}
                 for law, F in gains.items()}
    say(f"beyond: Floquet analysis and {sweep_points}-point frequency sweeps")
    floq = {law: floquet_analysis(system, F) for law, F in gains.items()}
    sweeps = {law: floquet_sweep(system, F, count=sweep_points) for law, F in gains.items()}
    say("beyond: ISO 14839-3 sensitivities")
    marg = {law: stability_margins(system, F) for law, F in gains.items()}
    say("beyond: region of attraction of the nonlinear loop")
    roa = {law: region_of_attraction(system, F, iterations=attraction_iterations) for law, F in gains.items()}
    return BeyondResults(system=system, gains=gains, limits=limits, x0=x0, t_end=t_end, responses=responses,
                         floquet=floq, sweeps=sweeps, margins=marg, attraction=roa, sweep_points=int(sweep_points),
                         seconds=time.perf_counter() - t0)


def beyond_figures(res: BeyondResults, out_dir: Path) -> list[Path]:
    """``beyond_{responses,floquet,sensitivity,attraction}.png`` and ``.svg``."""
    name = res.system.name
    files = plot_responses(res.responses, out_dir / "beyond_responses.png", gap=res.limits.gap, physical=True,
                           state_names=("x_c", "x_d", "y_c", "y_d"),
                           title=f"{name}: response from x0 = 1e-4 e1 (m) on the three models")
    files += plot_multipliers(res.sweeps, out_dir / "beyond_floquet.png",
                              title=f"{name}: time-periodic loop [5.4] against the electrical frequency")
    files += plot_sensitivities(res.margins, out_dir / "beyond_sensitivity.png", channel_names=list(CHANNELS),
                                title=f"{name}: input sensitivity, loop broken at each plant input")
    files += plot_attraction(res.attraction, out_dir / "beyond_attraction.png", gap=res.limits.gap,
                             title=f"{name}: largest initial displacement the nonlinear loop recovers from")
    return files


# ----------------------------------------------------------------------------- markdown
def _md_intro(res: BeyondResults) -> list[str]:
    return ["## Beyond the thesis: the real loop (time-periodic, nonlinear, limits, margins)\n",
            "The thesis designs every law on the averaged model [5.6] and argues that the `2w` ripple of the "
            "control gain [5.4] is filtered by the rotor's inertia. Here each gain is run on [5.4] and on the "
            "nonlinear four-pole network model, with contact (radial bearing displacement reaching "
            f"`h = {1e6 * res.limits.gap:.0f} um`) and coil current (`|u_k| > I_0 = {res.limits.bias_current:g} A`) "
            "watched as events.\n"]


def _md_responses(res: BeyondResults) -> list[str]:
    pr = res.system.parameters
    beta = float(magnetics(pr).beta)
    t_zero = (-beta / pr.w) % (math.pi / pr.w)
    ask = {law: float(np.max(np.abs(F @ res.x0))) for law, F in res.gains.items()}
    asks = ", ".join(f"{law} {v:.4f} A" for law, v in ask.items())
    x_start = float(abs(res.x0[0]))
    drift = [law for law, r in res.responses.items() if np.max(np.abs(r["ltp"].x[:, 0])) > x_start * (1 + 1e-6)]
    over = [law for law, r in res.responses.items() if any(e.kind == "current" for e in r["ltp"].events)]
    at_start = [law for law, v in ask.items() if v > res.limits.bias_current]
    L = ["### Responses on the three models\n",
         f"From the thesis's `x0 = 1e-4 e1` (m) the gains ask, at `t = 0`: {asks} (bias `I_0 = {pr.I_0:g} A`). "
         f"On [5.4] the control effectiveness `1 - cos(2wt + 2beta)` starts at {1 - math.cos(2 * beta):.3f} and "
         f"vanishes at `t = {1e3 * t_zero:.3f} ms` (`beta = {beta:.4f} rad`). "
         + ripple_sentence(drift, over, at_start)
         + " Current violations are marked (dotted lines) and the response integrated on; contact would end a run.\n",
         "![responses](beyond_responses.png)\n",
         "| law | model | max abs x1 (um) | max abs u (A) | first event | events | end |",
         "|---|---|---|---|---|---|---|"]
    for law, runs in res.responses.items():
        for m, r in runs.items():
            ev = (f"{r.events[0].kind} ch {r.events[0].channel} at {1e3 * r.events[0].time:.3f} ms"
                  if r.events else "none")
            end = f"contact at {1e3 * r.t[-1]:.3f} ms" if r.terminated else f"{1e3 * r.t[-1]:.0f} ms"
            L.append(f"| {law} | {m} | {1e6 * np.max(np.abs(r.x[:, 0])):.2f} | {np.max(np.abs(r.u)):.4f} | {ev} | "
                     f"{len(r.events)} | {end} |")
    L.append("")
    return L


def _md_floquet(res: BeyondResults) -> list[str]:
    pr = res.system.parameters
    first_f, first_s = next(iter(res.floquet.values())), next(iter(res.sweeps.values()))
    L = ["### Floquet stability of the ripple\n",
         f"Monodromy over one ripple period `T = pi/w = {1e3 * math.pi / pr.w:.4f} ms`; amplification "
         f"`max_t ||S Phi(t,0) S^-1||` with velocities divided by `w_n = {first_f.scale_frequency:.1f} rad/s` "
         "(open-loop negative-stiffness frequency). The critical `w` is the lowest electrical frequency above "
         "which the loop stays Floquet-stable (and, second, keeps the amplification below the threshold "
         f"`{first_s.threshold:.3f}`, below which no 1e-4 m initial displacement can reach the gap). "
         + floquet_sentence({law: f.max_abs_multiplier for law, f in res.floquet.items()}) + "\n",
         "![floquet](beyond_floquet.png)\n",
         "| law | max abs mu | ln(abs mu)/T (1/s) | LTI abscissa (1/s) | amplification in T | worst phase | all t | "
         "critical w stability (rad/s, Hz) | critical w amplification (rad/s, Hz) |",
         "|---|---|---|---|---|---|---|---|---|"]

    def wtxt(w: float, below: bool) -> str:
        if not math.isfinite(w):
            return "fails at top of sweep"
        return f"<= {w:.1f} (whole sweep)" if below else f"{w:.1f} ({w / (2 * math.pi):.1f} Hz)"

    for law in res.gains:
        f, s = res.floquet[law], res.sweeps[law]
        L.append(f"| {law} | {f.max_abs_multiplier:.5f} | {f.equivalent_exponent:.2f} | "
                 f"{f.lti_spectral_abscissa:.2f} | {f.max_amplification:.3f} | {f.worst_phase_amplification:.3f} | "
                 f"{_fmt(f.peak_amplification, '.3f')} | "
                 f"{wtxt(s.critical_w_stability, s.below_sweep_stability)} | "
                 f"{wtxt(s.critical_w_amplification, s.below_sweep_amplification)} |")
    L.append(f"\nNominal `w = {pr.w:.1f} rad/s` ({pr.w / (2 * math.pi):.0f} Hz); sweep "
             f"{first_s.w[0]:.1f}..{first_s.w[-1]:.1f} rad/s, {res.sweep_points} points, "
             "model re-derived at each `w` with the slip kept.\n")
    return L


def _md_margins(res: BeyondResults) -> list[str]:
    limits = " / ".join(f"{z:g}" for z in ZONE_LIMITS)
    limits_db = " / ".join(f"{20 * math.log10(z):.1f}" for z in ZONE_LIMITS)
    L = ["### ISO 14839-3 sensitivity zones\n",
         "Loop broken at each plant input (current amplitude), the other three closed; upper limits of "
         f"zones A / B / C: peak |S| {limits} ({limits_db} dB). "
         + zone_sentence({law: r.worst_zone for law, r in res.margins.items()}) + "\n",
         "![sensitivity](beyond_sensitivity.png)\n",
         "| law | channel | peak abs S | zone | GM up (dB) | GM down (dB) | PM (deg) |",
         "|---|---|---|---|---|---|---|"]
    for law, r in res.margins.items():
        for lp in r.loops:
            name = CHANNELS[lp.channel] if lp.channel < len(CHANNELS) else str(lp.channel)
            L.append(f"| {law} | {name} | {lp.sensitivity_peak:.4f} | {lp.zone} | {_fmt(lp.gain_margin_db, '.2f')} | "
                     f"{_fmt(lp.gain_reduction_margin_db, '.2f')} | {_fmt(lp.phase_margin_deg, '.2f')} |")
        L.append(f"| {law} | MIMO sigma_max | {r.mimo_sensitivity_peak:.4f} | | | | |")
    L.append("")
    return L


def _md_attraction(res: BeyondResults) -> list[str]:
    first = next(iter(res.attraction.values()))
    L = ["### Region of attraction of the nonlinear loop\n",
         f"Largest initial sensor displacement (at rest) from which the rotor recovers (no event, final "
         f"scaled state below {100 * first.recovery:g} % of the start within {1e3 * first.t_end:.1f} ms); "
         "bars: nonlinear model, ticks: the same limits on the linear time-periodic model. Directions: the "
         "sensor axes `x_c, x_d, y_c, y_d` (c: lower sensor, d: upper), `c@`/`d@`: radial at that angle in "
         "one sensor plane, `cyl@`: a translation (both sensors alike), `con@`: a tilt (opposite).\n",
         "![attraction](beyond_attraction.png)\n",
         "| law | smallest radius (um) | x_c | x_d | y_c | y_d | translation (min) | tilt (min) | "
         "limited by (smallest) |",
         "|---|---|---|---|---|---|---|---|---|"]
    for law, r in res.attraction.items():
        idx = {n: i for i, n in enumerate(r.names)}

        def smallest(prefix: str) -> str:
            vals = [r.radius[i] for n, i in idx.items() if n.startswith(prefix)]
            return f"{1e6 * min(vals):.1f}" if vals else "—"

        k = int(np.argmin(r.radius))
        axes = " | ".join(f"{1e6 * r.radius[idx[a]]:.1f}" if a in idx else "—" for a in _AXES)
        L.append(f"| {law} | {1e6 * r.radius[k]:.1f} ({r.names[k]}) | {axes} | {smallest('cyl@')} | "
                 f"{smallest('con@')} | {r.limited_by[k]} |")
    L.append(f"\n(Section computed in {res.seconds:.1f} s.)\n")
    return L


def beyond_merit(res: BeyondResults) -> dict[str, Any]:
    """Flat ``{name: float | str}`` of the key figures, per law (see :func:`beyond_section`)."""
    merit: dict[str, Any] = {}
    for law in res.gains:
        f, s, r, a = res.floquet[law], res.sweeps[law], res.margins[law], res.attraction[law]
        worst = max(r.loops, key=lambda lp: lp.sensitivity_peak)
        merit[f"{law}_floquet_max_abs_multiplier"] = f.max_abs_multiplier
        merit[f"{law}_floquet_equivalent_exponent"] = f.equivalent_exponent
        merit[f"{law}_lti_spectral_abscissa"] = f.lti_spectral_abscissa
        merit[f"{law}_max_amplification"] = f.max_amplification
        merit[f"{law}_critical_w_stability"] = s.critical_w_stability
        merit[f"{law}_critical_w_amplification"] = s.critical_w_amplification
        merit[f"{law}_sensitivity_peak_max"] = worst.sensitivity_peak
        merit[f"{law}_zone"] = r.worst_zone
        merit[f"{law}_mimo_sensitivity_peak"] = r.mimo_sensitivity_peak
        merit[f"{law}_attraction_min_radius_m"] = float(np.min(a.radius))
        nl = res.responses[law]["nonlinear"]
        merit[f"{law}_nonlinear_first_event"] = (f"{nl.events[0].kind}@{nl.events[0].time:.6g}s" if nl.events
                                                 else "none")
    merit["beyond_seconds"] = res.seconds
    return merit


def beyond_section(out_dir, progress: Callable[[str], None] | None = None, *,
                   designs: Mapping[str, np.ndarray] | None = None, system="prototype",
                   sweep_points: int = 200, attraction_iterations: int = 10) -> tuple[str, dict]:
    """Compute, plot and describe the beyond-the-thesis analyses of the prototype.

    Parameters
    ----------
    out_dir : str or Path
        Where the figures go (``beyond_*.png`` and ``.svg``); the markdown links them by name.
    progress : callable(str), optional
        Told what is being done (one short line per step).
    designs : mapping law -> gain (m, n), optional
        Gains already designed (e.g. by the thesis part of the report); default
        :func:`prototype_designs`.
    system : str or System
        Default the shipped prototype.
    sweep_points : int
        Frequencies in the Floquet sweep.
    attraction_iterations : int
        Bisection halvings for the region of attraction (10: the bracket is 1/1024 of the
        initial one, a fraction of a micrometre).

    Returns
    -------
    markdown : str
        The section, starting with a level-2 heading (unnumbered: the report numbers it).
    merit : dict
        Flat ``{name: float | str}`` of the key figures (per law): largest Floquet multiplier,
        equivalent exponent, within-period amplification, critical electrical frequencies,
        worst sensitivity peak and zone, MIMO peak, smallest radius of attraction, and the
        first limit event of the nonlinear response.

    Raises
    ------
    ArgumentError
        ``system`` is not a motor-bearing.
    """
    say = progress or (lambda msg: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sysm = load_system(system)
    if not sysm.is_physical:
        raise ArgumentError(f"the beyond-the-thesis section needs a motor-bearing system, not {sysm.name!r}")
    if designs is None:
        say("beyond: designing lqr, lqrd, pd2p")
        designs = prototype_designs(sysm)
    res = compute_beyond(sysm, designs, sweep_points=sweep_points, attraction_iterations=attraction_iterations,
                         say=say)
    beyond_figures(res, out_dir)
    md = _md_intro(res) + _md_responses(res) + _md_floquet(res) + _md_margins(res) + _md_attraction(res)
    return "\n".join(md), beyond_merit(res)
