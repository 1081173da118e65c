"""The part of ``mancal reproduce`` that goes beyond the thesis (prototype only).

The thesis designs and simulates on the averaged LTI model [5.6] only. This section puts each
design's gain on the time-periodic model [5.4] and on the nonlinear four-pole network model,
with the physical limits (gap, bias current) watched; computes the Floquet multipliers of the
``2w`` ripple and sweeps the electrical frequency; gives the ISO 14839-3 sensitivity zones; and
the region of attraction of the nonlinear loop.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
from mancal.errors import ArgumentError

__all__ = ["beyond_section", "prototype_designs", "LQRD_X0"]

#: The initial state the thesis's prototype LQRd gains come from (SPEC 8.1.1).
LQRD_X0 = 1e-4 * np.r_[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]

_LAWS = ("lqr", "lqrd", "pd2p")


def prototype_designs(system) -> dict[str, np.ndarray]:
    """Gains of the three laws on ``system`` (LQRd from :data:`LQRD_X0`)."""
    from mancal.design.dispatch import design

    out = {}
    for law in _LAWS:
        d = design(system, law, x0=LQRD_X0 if law == "lqrd" else None)
        if not d.ok:
            raise RuntimeError(f"the {law} design failed on {system.name}: {d.message}")
        out[law] = np.asarray(d.F, dtype=float)
    return out


def _fmt(v: float, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "inf" if v == math.inf else ("-inf" if v == -math.inf else "—")
    return format(v, spec)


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
        The section, starting with a level-2 heading.
    merit : dict
        Flat ``{name: float | str}`` of the key figures (per law): largest Floquet multiplier,
        equivalent exponent, within-period amplification, critical electrical frequencies,
        worst sensitivity peak and zone, MIMO peak, smallest radius of attraction, and the
        first limit event of the nonlinear response.
    """
    from mancal.analysis.attraction import plot_attraction, region_of_attraction
    from mancal.analysis.floquet import floquet_analysis, floquet_sweep, plot_multipliers
    from mancal.analysis.margins import plot_sensitivities, stability_margins
    from mancal.simulation.simulate import physical_limits, plot_responses, simulate
    from mancal.model.systems import load_system

    say = progress or (lambda msg: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sysm = load_system(system)
    if not sysm.is_physical:
        raise ArgumentError(f"the beyond-the-thesis section needs a motor-bearing system, not {sysm.name!r}")
    t0 = time.perf_counter()
    if designs is None:
        say("beyond: designing lqr, lqrd, pd2p")
        designs = prototype_designs(sysm)
    gains = {law: np.asarray(F, dtype=float) for law, F in designs.items()}
    limits = physical_limits(sysm)
    x0 = 1e-4 * np.eye(sysm.n)[0]
    t_end = 0.02
    pr = sysm.parameters

    say("beyond: simulating each design on the LTI, LTP and nonlinear models")
    # Contact ends a run (the network model is singular there); a current violation is recorded
    # and the response integrated on, so that the plots show what the loop does.
    responses = {law: {m: simulate(sysm, F, x0, t_end, model=m, limits=limits, terminal=("contact",))
                       for m in ("lti", "ltp", "nonlinear")}
                 for law, F in gains.items()}
    plot_responses(responses, out_dir / "beyond_responses.png", gap=limits.gap,
                   title=f"{sysm.name}: response from x0 = 1e-4 e1 on the three models")

    say(f"beyond: Floquet analysis and {sweep_points}-point frequency sweeps")
    floq = {law: floquet_analysis(sysm, F) for law, F in gains.items()}
    sweeps = {law: floquet_sweep(sysm, F, count=sweep_points) for law, F in gains.items()}
    plot_multipliers(sweeps, out_dir / "beyond_floquet.png",
                     title=f"{sysm.name}: time-periodic loop [5.4] against the electrical frequency")

    say("beyond: ISO 14839-3 sensitivities")
    marg = {law: stability_margins(sysm, F) for law, F in gains.items()}
    plot_sensitivities(marg, out_dir / "beyond_sensitivity.png",
                       channel_names=["u_ax", "u_bx", "u_ay", "u_by"],
                       title=f"{sysm.name}: input sensitivity, loop broken at each plant input")

    say("beyond: region of attraction of the nonlinear loop")
    roa = {law: region_of_attraction(sysm, F, iterations=attraction_iterations) for law, F in gains.items()}
    plot_attraction(roa, out_dir / "beyond_attraction.png", gap=limits.gap,
                    title=f"{sysm.name}: largest initial displacement the nonlinear loop recovers from")
    elapsed = time.perf_counter() - t0

    # ---------------------------------------------------------------- markdown
    L = []
    L.append("## Beyond the thesis: the real loop (time-periodic, nonlinear, limits, margins)\n")
    L.append("The thesis designs every law on the averaged model [5.6] and argues that the `2w` ripple of the "
             "control gain [5.4] is filtered by the rotor's inertia. Here each gain is run on [5.4] and on the "
             f"nonlinear four-pole network model, with contact (radial bearing displacement reaching "
             f"`h = {1e6 * limits.gap:.0f} um`) and coil current (`|u_k| > I_0 = {limits.bias_current:g} A`) "
             "watched as events.\n")
    L.append("### Responses on the three models\n")
    from mancal.model.evaluate import magnetics

    beta = float(magnetics(pr).beta)
    t_zero = (-beta / pr.w) % (math.pi / pr.w)
    asks = ", ".join(f"{law} {float(np.max(np.abs(F @ x0))):.4f} A" for law, F in gains.items())
    L.append(f"From the thesis's `x0 = 1e-4 e1` the gains ask, at `t = 0`: {asks} (bias `I_0 = {pr.I_0:g} A`). "
             f"On [5.4] the control effectiveness `1 - cos(2wt + 2beta)` starts at {1 - math.cos(2 * beta):.3f} and "
             f"vanishes at `t = {1e3 * t_zero:.3f} ms` (`beta = {beta:.4f} rad`): the rotor first drifts outward and "
             "the command grows past the bias. Current violations are marked (dotted lines) and the response "
             "integrated on; contact would end a run.\n")
    L.append("![responses](beyond_responses.png)\n")
    L.append("| law | model | max abs x1 (um) | max abs u (A) | first event | events | end |")
    L.append("|---|---|---|---|---|---|---|")
    for law, res in responses.items():
        for m, r in res.items():
            ev = (f"{r.events[0].kind} ch {r.events[0].channel} at {1e3 * r.events[0].time:.3f} ms"
                  if r.events else "none")
            end = f"contact at {1e3 * r.t[-1]:.3f} ms" if r.terminated else f"{1e3 * r.t[-1]:.0f} ms"
            L.append(f"| {law} | {m} | {1e6 * np.max(np.abs(r.x[:, 0])):.2f} | {np.max(np.abs(r.u)):.4f} | {ev} | "
                     f"{len(r.events)} | {end} |")
    L.append("")
    L.append("### Floquet stability of the ripple\n")
    L.append(f"Monodromy over one ripple period `T = pi/w = {1e3 * math.pi / pr.w:.4f} ms`; amplification "
             f"`max_t ||S Phi(t,0) S^-1||` with velocities divided by `w_n = {next(iter(floq.values())).scale_frequency:.1f} rad/s` "
             "(open-loop negative-stiffness frequency). The critical `w` is the lowest electrical frequency above "
             "which the loop stays Floquet-stable (and, second, keeps the amplification below the threshold "
             f"`{next(iter(sweeps.values())).threshold:.3f}`, which guarantees that no 1e-4 m initial displacement reaches the gap).\n")
    L.append("![floquet](beyond_floquet.png)\n")
    L.append("| law | max abs mu | ln(abs mu)/T (1/s) | LTI abscissa (1/s) | amplification in T | worst phase | all t | critical w stability (rad/s, Hz) | critical w amplification (rad/s, Hz) |")
    L.append("|---|---|---|---|---|---|---|---|---|")

    def wtxt(w, below):
        if not math.isfinite(w):
            return "fails at top of sweep"
        return (f"<= {w:.1f} (whole sweep)" if below else f"{w:.1f} ({w / (2 * math.pi):.1f} Hz)")

    for law in gains:
        f, s = floq[law], sweeps[law]
        L.append(f"| {law} | {f.max_abs_multiplier:.5f} | {f.equivalent_exponent:.2f} | {f.lti_spectral_abscissa:.2f} | "
                 f"{f.max_amplification:.3f} | {f.worst_phase_amplification:.3f} | {_fmt(f.peak_amplification, '.3f')} | "
                 f"{wtxt(s.critical_w_stability, s.below_sweep_stability)} | "
                 f"{wtxt(s.critical_w_amplification, s.below_sweep_amplification)} |")
    L.append(f"\nNominal `w = {pr.w:.1f} rad/s` ({pr.w / (2 * math.pi):.0f} Hz); sweep "
             f"{sweeps[next(iter(gains))].w[0]:.1f}..{sweeps[next(iter(gains))].w[-1]:.1f} rad/s, {sweep_points} points, "
             "model re-derived at each `w` with the slip kept.\n")
    L.append("### ISO 14839-3 sensitivity zones\n")
    L.append("Loop broken at each plant input (current amplitude), the other three closed; zone limits 3 / 4 / 5 "
             "(9.5 / 12 / 14 dB).\n")
    L.append("![sensitivity](beyond_sensitivity.png)\n")
    L.append("| law | channel | peak abs S | zone | GM up (dB) | GM down (dB) | PM (deg) |")
    L.append("|---|---|---|---|---|---|---|")
    names = ["u_ax", "u_bx", "u_ay", "u_by"]
    for law, r in marg.items():
        for lp in r.loops:
            L.append(f"| {law} | {names[lp.channel] if lp.channel < 4 else lp.channel} | {lp.sensitivity_peak:.4f} | "
                     f"{lp.zone} | {_fmt(lp.gain_margin_db, '.2f')} | {_fmt(lp.gain_reduction_margin_db, '.2f')} | "
                     f"{_fmt(lp.phase_margin_deg, '.2f')} |")
        L.append(f"| {law} | MIMO sigma_max | {r.mimo_sensitivity_peak:.4f} | | | | |")
    L.append("")
    L.append("### Region of attraction of the nonlinear loop\n")
    first = next(iter(roa.values()))
    L.append(f"Largest initial sensor displacement (at rest) from which the rotor recovers (no event, final "
             f"scaled state below {100 * first.recovery:g} % of the start within {1e3 * first.t_end:.1f} ms); "
             "bars: nonlinear model, ticks: the same limits on the linear time-periodic model.\n")
    L.append("![attraction](beyond_attraction.png)\n")
    L.append("| law | smallest radius (um) | x_c | x_d | y_c | y_d | translation (min) | tilt (min) | limited by (smallest) |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for law, r in roa.items():
        idx = {n: i for i, n in enumerate(r.names)}
        cyl = min(r.radius[i] for n, i in idx.items() if n.startswith("cyl@"))
        con = min(r.radius[i] for n, i in idx.items() if n.startswith("con@"))
        k = int(np.argmin(r.radius))
        L.append(f"| {law} | {1e6 * r.radius[k]:.1f} ({r.names[k]}) | "
                 + " | ".join(f"{1e6 * r.radius[idx[a]]:.1f}" for a in ("x_c", "x_d", "y_c", "y_d"))
                 + f" | {1e6 * cyl:.1f} | {1e6 * con:.1f} | {r.limited_by[k]} |")
    L.append(f"\n(Section computed in {elapsed:.1f} s.)\n")

    # ---------------------------------------------------------------- merit
    merit: dict = {}
    for law in gains:
        f, s, r, a = floq[law], sweeps[law], marg[law], roa[law]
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
        nl = responses[law]["nonlinear"]
        merit[f"{law}_nonlinear_first_event"] = (f"{nl.events[0].kind}@{nl.events[0].time:.6g}s" if nl.events else "none")
    merit["beyond_seconds"] = elapsed
    return "\n".join(L), merit
