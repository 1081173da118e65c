"""The Markdown of the thesis-to-machine section (:mod:`mancal.report.machine`), built from its results.

Examples
--------
>>> from mancal.report.machine_markdown import format_value
>>> format_value(None), format_value(1.23456)
('—', '1.235')
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from mancal.report.machine_results import (COST_SUBSTEPS, INITS, MODELS, SAME_CONTROLLER_RTOL, DesignOnLoop,
                                           MachineResults)
from mancal.report.markdown import join_names, yes_no

__all__ = ["machine_markdown", "format_value"]


def format_value(v: float | None, spec: str = ".4g") -> str:
    """``v`` formatted, or a dash for a missing or non-finite value."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return format(v, spec)


def _peaks_txt(d: DesignOnLoop, init: str) -> str:
    return " / ".join(format_value(d.peak(m, init), ".3f") for m in MODELS)


def _run_note(d: DesignOnLoop, init: str) -> str:
    ends = [f"{m}: contact at {1e3 * r.t[-1]:.2f} ms" for m in MODELS
            if (r := d.runs.get((m, init))) is not None and r.terminated]
    return "; ".join(ends)


def _md_intro(res: MachineResults) -> list[str]:
    lp = res.loop
    pr = res.system.parameters
    return ["## From the thesis to the machine\n",
            f"The loop a bearing runs (SPEC 9.2, `LoopSpec` defaults): a digital controller sampling every "
            f"`T_s = {1e6 * lp.digital.Ts:g} us` with a computation delay of {lp.digital.delay_samples} sample(s) "
            f"and a zero-order hold, current amplifiers of {lp.amplifier.bandwidth_hz / 1e3:g} kHz, position "
            f"sensors of {lp.sensor.bandwidth_hz / 1e3:g} kHz; only the sensor signals are measured. Every response "
            f"starts from the thesis's `x0 = 1e-4 e1` (m) with the sensors settled on it, the currents at zero, and "
            f"is simulated for {1e3 * res.t_end:g} ms; the limit watched is the bias `I_0 = {pr.I_0:g} A` (a coil "
            f"amplitude `I_0 -+ i_k` that stays positive).\n"]


def _md_thesis(res: MachineResults) -> list[str]:
    I0 = float(res.system.parameters.I_0)
    th = res.thesis
    if not th:
        return []
    L = ["### The thesis's designs on the realistic loop\n",
         "Each state feedback `u = F_p x_p + F_v x_p'` is realized from the position sensors with the velocity part "
         f"through a filtered derivative, `u = F_p y + F_v s/(tau s + 1) y` with `tau = T_s = {1e6 * res.tau:g} us` "
         "(one filter per sensor, discretized exactly under zero-order hold; for PD2p this is the tied filtered PD "
         "of the specs). Stability is the spectral radius of the sampled closed loop. Current peaks `max |i_k|` "
         "over all coils on the LTI / time-periodic / nonlinear models, with the controller state *settled* on "
         "the first reading and with it *zero* (then the filtered derivative sees the whole initial reading as a "
         "step at `t = 0`).\n"]
    stable = [d.name for d in th if d.stabilizing]
    unstable = [d.name for d in th if not d.stabilizing]
    s1 = (f"On the sampled loop {join_names(stable)} {'is' if len(stable) == 1 else 'are'} stable"
          if stable else "None of the thesis's designs is stable on the sampled loop")
    s1 += (f"; {join_names(unstable)} {'is' if len(unstable) == 1 else 'are'} not." if unstable else ".")
    sent = [s1]
    for init in INITS:
        keep = [d.name for d in th
                if d.stabilizing and len(d.within(I0, init)) == 3 and all(d.within(I0, init).values())]
        over = {d.name: [m for m, ok in d.within(I0, init).items() if not ok] for d in th if d.stabilizing}
        over = {k: v for k, v in over.items() if v}
        if not (keep or over):
            continue
        txt = f"With the controller state {init}, "
        if keep:
            txt += f"{_keeps(keep)} every coil current within `I_0` on all three models"
            txt += "; " if over else "."
        if over:
            txt += "; ".join(f"{k} exceeds `I_0` on the {join_names(v)} model{'s' if len(v) > 1 else ''}"
                             for k, v in over.items()) + "."
        sent.append(txt)
    zero_lti: dict[str, float] = {}
    for d in th:
        pk = d.peak("lti", "zero")
        if pk is not None:
            zero_lti[d.name] = pk
    if zero_lti:
        k = max(zero_lti, key=lambda n: zero_lti[n])
        sent.append(f"The derivative kick with a zero controller state reaches {zero_lti[k]:.2f} A ({k}, LTI model), "
                    f"{zero_lti[k] / I0:.1f} times `I_0`.")
    L.append(" ".join(sent) + "\n")
    L += ["| design | spectral radius | stable | peak abs i, settled: lti / ltp / nonlinear (A) | "
          "peak abs i, zero: lti / ltp / nonlinear (A) | cost from x0, settled | ratio to bound | notes |",
          "|---|---|---|---|---|---|---|---|"]
    for d in th:
        c = d.costs.get("settled")
        notes = "; ".join(x for x in (_run_note(d, "settled"), _run_note(d, "zero")) if x)
        L.append(f"| {d.name} | {d.spectral_radius:.5f} | {yes_no(d.stabilizing)} | {_peaks_txt(d, 'settled')} | "
                 f"{_peaks_txt(d, 'zero')} | {format_value(None if c is None else c['x0'], '.5g')} | "
                 f"{format_value(d.ratio.get('settled'), '.4f')} | {notes or '—'} |")
    L.append("")
    # sensitivity: the sensor point against the state-feedback analysis
    L += ["Sensitivity. At the **sensor point** (ISO 14839-3: a disturbance added to each sensor signal, the other "
          "loops closed; peaks certified by Hamiltonian bisection) and, for comparison, the **state-feedback "
          "analysis broken at the plant input on the ideal loop** (what the thesis's designs give without the "
          "realistic loop; Kalman's inequality keeps LQR's there at or below 1"
          + (f", computed here: MIMO peak {res.get('LQR').state_feedback.mimo_sensitivity_peak:.4f}"
             if any(d.name == "LQR" and d.state_feedback is not None for d in th) else "") + ").\n"]
    names = list(res.system.state_names)[:4]
    L += [f"| design | point | {' | '.join(names)} | MIMO | worst zone |",
          "|---|---|" + "---|" * len(names) + "---|---|"]
    for d in th:
        if d.sensitivity is not None:
            s = d.sensitivity
            L.append(f"| {d.name} | sensor (realistic loop) | " + " | ".join(
                f"{p:.3f} zone {z}" for p, z in zip(s.peaks, s.zones)) + f" | {s.mimo_peak:.3f} | {max(s.zones)} |")
        if d.state_feedback is not None:
            r = d.state_feedback
            cells = [f"{lp.sensitivity_peak:.3f} zone {lp.zone}" for lp in r.loops]
            chans = ", ".join(res.system.input_names)
            L.append(f"| {d.name} | plant input (state feedback, ideal loop; channels {chans}) | "
                     + " | ".join(cells) + f" | {r.mimo_sensitivity_peak:.3f} | {r.worst_zone} |")
    sens = {d.name: max(d.sensitivity.zones) for d in th if d.sensitivity is not None}
    sf = {d.name: d.state_feedback.worst_zone for d in th if d.state_feedback is not None}
    if sens and sf:
        differ = [n for n in sens if n in sf and sens[n] != sf[n]]
        txt = ("\nWorst zones at the sensor point: " + ", ".join(f"{k} zone {v}" for k, v in sens.items())
               + "; at the plant input of the ideal loop: " + ", ".join(f"{k} zone {v}" for k, v in sf.items()) + ". ")
        txt += (f"The ideal-loop analysis gives a different zone for {join_names(differ)}. " if differ
                else "The two points give the same zones here. ")
        worst = [(d.name, max(d.state_feedback.loops, key=lambda lp: lp.sensitivity_peak).sensitivity_peak,
                  max(d.sensitivity.peaks)) for d in th if d.sensitivity is not None and d.state_feedback is not None]
        txt += "Largest per-channel peak, plant input of the ideal loop against the sensor point: " + "; ".join(
            f"{n} {a:.3f} against {b:.3f}" for n, a, b in worst) + ".\n"
        L.append(txt)
    return L


def _constraint_txt(c: Mapping[str, Any]) -> tuple[str, str]:
    v, lim = float(c["value"]), float(c["limit"])
    kind = c.get("kind", "")
    if kind in ("current",) or str(c.get("name", "")).startswith(("current", "held")):
        return f"{v:.4f} A", f"{lim:.4g} A"
    if kind == "gap":
        return f"{1e6 * v:.2f} um", f"{1e6 * lim:.2f} um"
    return f"{v:.4g}", f"{lim:.4g}"


def _info(d: DesignOnLoop) -> dict:
    return d.spec or {}


def _keeps(names: list[str]) -> str:
    return f"{join_names(names)} keep{'s' if len(names) == 1 else ''}"


def _md_specs(res: MachineResults) -> list[str]:
    I0 = float(res.system.parameters.I_0)
    sp = res.specs
    if not sp:
        return []
    L = ["### Output-feedback designs of the shipped specs\n",
         "Each shipped controller spec (`mancal design controller --spec NAME`) designed on the same loop, from "
         "the sensors only; the unconstrained specs first (they are the *without constraints* of the others, "
         "which start from them). Design cost: the spec's own criterion on the augmented sampled loop. Current "
         "peaks with the controller state the design assumed.\n",
         "| spec | form | constraints | stable (spectral radius) | design cost | penalty of the constraints | "
         "peak abs i: lti / ltp / nonlinear (A) | within I_0 on | design time (s) |",
         "|---|---|---|---|---|---|---|---|---|"]
    for d in sp:
        s = _info(d)
        kinds = sorted({str(c.get("kind", "")) for c in s.get("constraints", [])})
        pen = s.get("penalty")
        pen_txt = "—"
        if pen:
            rel = float(pen["relative"])
            vs = s.get("base") or "its unconstrained design"
            pen_txt = (f"{100 * rel:+.3f} % (vs {vs})" if abs(rel) >= 5e-6 else
                       f"none: {rel:+.1e} relative (vs {vs})")
        within = [m for m, ok in d.within(I0).items() if ok]
        same = f" (= {d.same_as})" if d.same_as else ""
        L.append(f"| {d.name}{same} | {s.get('form', '')} | {', '.join(kinds) if kinds else 'none'} | "
                 f"{yes_no(d.stabilizing)} ({d.spectral_radius:.5f}) | "
                 f"{format_value(s.get('cost'), '.6g')} ({s.get('criterion')}) | {pen_txt} | {_peaks_txt(d, d.init)} | "
                 f"{join_names(within)} | {format_value(s.get('design_time_s'), '.1f')} |")
    L.append("")
    # sentences: which keep I_0 where
    cons = [d for d in sp if _info(d).get("constrained")]
    unc = [d for d in sp if not _info(d).get("constrained")]
    sent = []
    for group, label in ((unc, "Without constraints"), (cons, "With constraints")):
        if not group:
            continue
        full = [d.name for d in group if len(d.within(I0)) == 3 and all(d.within(I0).values())]
        lti_only = [d.name for d in group if d.within(I0).get("lti") and not all(d.within(I0).values())]
        txt = f"{label}, "
        txt += (f"{_keeps(full)} every current within `I_0` on all three models" if full
                else "no design keeps every current within `I_0` on all three models")
        if lti_only:
            txt += f"; {_keeps(lti_only)} it on the LTI model only"
        sent.append(txt + ".")
    inactive = [d.name for d in cons
                if _info(d)["constraints"] and not any(c.get("active") for c in _info(d)["constraints"])]
    if inactive:
        sent.append(f"No constraint is active at the optimum of {join_names(inactive)}: the unconstrained optimum "
                    "already meets its limits there.")
    active = [f"{c.get('name')} of {d.name} (multiplier {float(c.get('multiplier') or 0.0):.3g})"
              for d in cons for c in _info(d)["constraints"] if c.get("active")]
    if active:
        sent.append(f"Active at the optimum: {join_names(active)}.")
    twins = [f"{d.name} is {d.same_as}" for d in sp if d.same_as]
    if twins:
        sent.append(f"The same controller (discrete gains equal to {SAME_CONTROLLER_RTOL:g} relative; its "
                    f"simulations are reused): {'; '.join(twins)}.")
    L.append(" ".join(sent) + "\n")
    if res.best is not None:
        b = res.get(res.best)
        L.append(f"Best constrained design (rule: {res.best_rule}): **{b.name}**, current peaks "
                 f"{_peaks_txt(b, b.init)} A (lti / ltp / nonlinear).\n")
    # constraints table
    rows = [(d, c) for d in cons for c in _info(d)["constraints"]]
    if rows:
        L += ["Constraints at each constrained optimum (value, limit, active: at the limit with a positive "
              "multiplier; multiplier in units of the cost for the normalized row `value/limit <= 1`).\n",
              "| spec | constraint | method | value | limit | satisfied | active | multiplier |",
              "|---|---|---|---|---|---|---|---|"]
        for d, c in rows:
            v, lim = _constraint_txt(c)
            L.append(f"| {d.name} | {c.get('name')} | {c.get('method', '')} | {v} | {lim} | "
                     f"{yes_no(bool(c.get('satisfied')))} | {'yes' if c.get('active') else 'no'} | "
                     f"{format_value(c.get('multiplier'), '.3g')} |")
        L.append("")
    # sensitivity table
    names = list(res.system.state_names)[:4]
    L += ["Sensitivity at the sensor point (per channel with the others closed, and MIMO; Hamiltonian-certified):\n",
          f"| spec | {' | '.join(names)} | MIMO | at (Hz) | worst zone |",
          "|---|" + "---|" * len(names) + "---|---|---|"]
    for d in sp:
        if d.sensitivity is None:
            L.append(f"| {d.name} | " + " | ".join("—" for _ in names) + " | — | — | — |")
            continue
        ss = d.sensitivity
        L.append(f"| {d.name} | " + " | ".join(f"{p:.3f} zone {z}" for p, z in zip(ss.peaks, ss.zones))
                 + f" | {ss.mimo_peak:.3f} | {ss.mimo_peak_hz:.3g} | {max(ss.zones)} |")
    zones = {d.name: max(d.sensitivity.zones) for d in sp if d.sensitivity is not None}
    a = [n for n, z in zones.items() if z == "A"]
    txt = f"Zone A on every channel: {join_names(a)}." if a else "No spec design is in zone A on every channel."
    if len(a) < len(zones):
        txt += " Not in zone A: " + ", ".join(f"{n} (zone {z})" for n, z in zones.items() if z != "A") + "."
    L.append("\n" + txt + "\n")
    sampling = [(d.name, _info(d)["sampling"]) for d in sp if _info(d).get("sampling")]
    if sampling:
        L.append("What sampling, hold and delay cost (unconstrained designs, design criterion): " + "; ".join(
            f"{n}: sampled {x['sampled_cost']:.6g} against continuous {x['continuous_cost']:.6g}, ratio "
            f"{x['ratio']:.4f}" for n, x in sampling) + ".\n")
    return L


def _md_bound(res: MachineResults) -> list[str]:
    b = res.bound
    below_lqr = b.cost <= b.unconstrained_cost * (1 + 1e-12)
    lim_active = b.active.get("current", 0) + b.active.get("gap", 0)
    L = ["### Against the constrained optimal bound\n",
         f"The bound (SPEC 9.4, `mancal bound`, LTI model, {b.intervals} input intervals, horizon "
         f"{1e3 * b.horizon_s:.2f} ms): `{b.cost:.6g}`; the unconstrained LQR value `x0' P x0` is "
         f"`{b.unconstrained_cost:.6g}`, and {lim_active} node value(s) of the optimal input are at a limit. "
         f"What it certifies, as the bound states it: *{b.claim}*.\n",
         "The bound minimizes `int (x'Qx + i'Ri) dt` over the coil currents `i` driving the mechanical plant; the "
         "specs' design criterion (trace criterion on the augmented loop, an average over unit initial states) is "
         "a different quantity and is not divided by it. For the ratio each design's cost *from the same x0* is "
         "computed exactly on the sampled LTI loop: `int_0^inf (x'Qx + i'Ri) dt` with `i` the currents that flow "
         "(amplifier outputs), between samples included (Van Loan weights, discrete Lyapunov equation), sensors "
         "settled on `x0` and the controller state as stated: the bound's functional on the bound's model. "
         + (("The bound lies below the unconstrained LQR value, which no input at all can beat, so every ratio "
             "below is at least 1 whether or not the design keeps the limits.") if below_lqr else
            ("The bound covers the designs whose trajectories keep its limits (admissible); a ratio below 1 can "
             "only belong to a design that breaks them.")) + "\n",
         f"| design | controller state | cost from x0 (exact) | simulated over {1e3 * b.horizon_s:.2f} ms "
         f"(trapezoidal, {COST_SUBSTEPS} points per sample) | ratio to bound | admissible (the bound's limits "
         "kept on the LTI run) |",
         "|---|---|---|---|---|---|"]
    for d in res.designs:
        for init in sorted(d.costs, key=INITS.index):
            c = d.costs[init]
            label = f"thesis {d.name}" if d.kind == "thesis" else d.name
            L.append(f"| {label} | {init} | {c['x0']:.6g} | {c['simulated_x0']:.6g} | {d.ratio[init]:.4f} | "
                     f"{yes_no(c['admissible'])} |")
    ratios: dict[tuple[str, str], float] = {(d.name, i): v for d in res.designs for i, v in d.ratio.items()}
    if ratios:
        lo = min(ratios, key=lambda k: ratios[k])
        hi = max(ratios, key=lambda k: ratios[k])
        L.append(f"\nRatios from {ratios[lo]:.4f} ({lo[0]}, controller {lo[1]}) to {ratios[hi]:.4f} "
                 f"({hi[0]}, controller {hi[1]}); "
                 + ("all are at least 1." if min(ratios.values()) >= 1 - 1e-9 else
                    "**some are below 1**: those designs leave the bound's limits.") + "\n")
    return L


def _md_figures(res: MachineResults) -> list[str]:
    L = ["### Responses and sensitivities\n"]
    if res.thesis and any(d.name == "PD2p" for d in res.thesis):
        L.append(f"First coil current on the three models: the thesis's PD2p with the controller settled and zero, "
                 f"and {res.best or 'no constrained design'} (the best constrained design); dotted: `+-I_0`.\n")
        L.append("![machine responses](machine_responses.png)\n")
    L.append("Sensitivity magnitude at the sensor point per channel (and MIMO, dashed) up to the Nyquist frequency, "
             "with the zone limits 3, 4 and 5 (dotted; designs with the same controller as another are drawn once).\n")
    L.append("![machine sensitivity](machine_sensitivity.png)\n")
    L.append(f"(Section computed in {res.seconds:.1f} s.)\n")
    return L


def machine_markdown(res: MachineResults) -> list[str]:
    """The section's Markdown lines: the loop, the thesis's designs, the spec designs, the bound, the figures.

    Examples
    --------
    >>> from mancal.report.machine_markdown import machine_markdown
    >>> callable(machine_markdown)
    True
    """
    return _md_intro(res) + _md_thesis(res) + _md_specs(res) + _md_bound(res) + _md_figures(res)
