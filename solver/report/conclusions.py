"""The report's sentences that state a result, each a function of the computed values.

Every sentence of ``report.md`` that says what was found is built here from the numbers and
flags the sections computed, never written as a fixed string next to a branch: "as the thesis
says" appears only when the computed outcome is the thesis's, "the margin, not the plant, ends
those rays" only when such rays were found. Each function is pure, so the tests can flip an
input and see the sentence change.

Examples
--------
>>> print(second_start_sentence("stabilizing optimum", "stabilizing optimum", 22))
from the full-precision values the second start reaches the stabilizing optimum in 22 iterations,
as the thesis says
>>> print(second_start_sentence("stabilizing optimum", "non-stabilizing fixed point", 23))
from the full-precision values the second start converges to the non-stabilizing fixed point in 23
iterations, not the stabilizing optimum the thesis reports
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

from mancal.report.markdown import join_names

__all__ = [
    "OUTCOMES", "outcome_phrase", "lqrd_x0_sentence", "lqrd_eigenvalue_sentence", "lqrd_e1_sentence",
    "printed_start_sentence", "matlab_stream_sentence", "second_start_sentence", "rounding_sentence",
    "margin_rays_sentence", "landscape_sentence", "random_starts_sentence", "ripple_sentence",
    "floquet_sentence", "zone_sentence",
]

#: The outcomes of a fixed-point run, as the report names them.
OUTCOMES = ("stabilizing optimum", "stabilizing fixed point", "non-stabilizing fixed point", "no convergence")


def outcome_phrase(outcome: str) -> str:
    """What a run "does": ``"reaches the stabilizing optimum"``, ``"does not converge"``, ...

    Examples
    --------
    >>> outcome_phrase("no convergence"), outcome_phrase("non-stabilizing fixed point")
    ('does not converge', 'converges to the non-stabilizing fixed point')
    """
    if outcome == "no convergence":
        return "does not converge"
    if outcome == "non-stabilizing fixed point":
        return "converges to the non-stabilizing fixed point"
    return f"reaches the {outcome}"


def lqrd_x0_sentence(F_D_within_printed: bool) -> str:
    """Ex. 5.3's initial state: the printed gains do or do not come from ``1e-4 [1,1,0,0]'``.

    Examples
    --------
    >>> lqrd_x0_sentence(False).startswith("From `x0 = 1e-4 [1, 1, 0, 0]'` the iteration does not")
    True
    """
    if F_D_within_printed:
        return ("The thesis says Ex. 5.3 uses `x0 = 1e-4 e1`, but its printed gains come from "
                "`x0 = 1e-4 [1, 1, 0, 0]'` (SPEC 8.1 item 1): from there the iteration reproduces `F_D` "
                "to the printed digits (table).")
    return ("From `x0 = 1e-4 [1, 1, 0, 0]'` the iteration does not reproduce the printed `F_D` to the "
            "printed digits (table), so SPEC 8.1 item 1 (the gains come from that `x0`, not from the "
            "`1e-4 e1` Ex. 5.3 states) is not confirmed here.")


def lqrd_eigenvalue_sentence(ours_within: bool, printed_within: bool, difference: float) -> str:
    """Whose eigenvalues the thesis printed: those of the unrounded gain or of its rounded ``F_D``.

    Parameters
    ----------
    ours_within : bool
        The eigenvalues of our (unrounded) gain agree with the printed ones to the printed digits.
    printed_within : bool
        The eigenvalues of the printed (4-digit) ``F_D`` do.
    difference : float
        Largest distance between the two sets of eigenvalues.

    Examples
    --------
    >>> lqrd_eigenvalue_sentence(False, True, 7.2e-5)[:60]
    'The closed-loop eigenvalues printed in the thesis are those '
    >>> lqrd_eigenvalue_sentence(True, True, 1e-6)[:40]
    'Both the unrounded gain and the printed '
    """
    d = f"{difference:.1e}"
    if printed_within and not ours_within:
        return ("The closed-loop eigenvalues printed in the thesis are those of its rounded `F_D` (row above): "
                f"the eigenvalues of the unrounded gain differ from them by up to {d}, more than half a unit "
                "of the 4th printed digit, because rounding the gain to 4 digits moves them that much.")
    if printed_within and ours_within:
        return (f"Both the unrounded gain and the printed (rounded) `F_D` give the printed eigenvalues to the "
                f"printed digits (the two sets differ by up to {d}).")
    if ours_within:
        return (f"The unrounded gain gives the printed eigenvalues; the printed (rounded) `F_D` does not "
                f"(the two sets differ by up to {d}).")
    return ("Neither the unrounded gain nor the printed (rounded) `F_D` gives the printed eigenvalues to the "
            f"printed digits (the two sets differ by up to {d}).")


def lqrd_e1_sentence(message: str, ok: bool, matches_printed: bool) -> str:
    """What the iteration does from ``x0 = 1e-4 e1``, the initial state Ex. 5.3 (or 5.4) states.

    Parameters
    ----------
    message : str
        The design's own message.
    ok : bool
        It converged to a stabilizing gain.
    matches_printed : bool
        That gain agrees with the printed ``F_D`` to the printed digits.

    Examples
    --------
    >>> lqrd_e1_sentence("lost stability", False, False)
    'lost stability. So the printed `F_D` cannot come from that `x0`.'
    """
    if not ok:
        return f"{message}. So the printed `F_D` cannot come from that `x0`."
    if matches_printed:
        return f"{message}. It reproduces the printed `F_D` as well, so that `x0` may be the one used."
    return f"{message}. It converges to a different gain than the printed `F_D`, so that is not the `x0` used."


def printed_start_sentence(thesis_outcome: str, thesis_iterations: int, outcome: str, iterations: int) -> str:
    """The second random start of Ex. 6.3 as printed (4 digits) against what the thesis reports.

    Examples
    --------
    >>> print(printed_start_sentence("stabilizing optimum", 21, "non-stabilizing fixed point", 34))
    The thesis reports the stabilizing optimum after 21 iterations. From the matrix as printed (4
    digits) the iteration instead converges to the non-stabilizing fixed point (34 iterations).
    >>> printed_start_sentence("stabilizing optimum", 21, "stabilizing optimum", 21)[-60:]
    'eration reaches the stabilizing optimum too (21 iterations).'
    """
    head = (f"The thesis reports the {thesis_outcome} after {thesis_iterations} iterations. From the matrix "
            "as printed (4 digits) the iteration")
    if outcome == thesis_outcome:
        return f"{head} {outcome_phrase(outcome)} too ({iterations} iterations)."
    return f"{head} instead {outcome_phrase(outcome)} ({iterations} iterations)."


def matlab_stream_sentence(matches: bool) -> str:
    """Whether the printed random starts are MATLAB's legacy ``rand`` stream rounded to 4 digits.

    Examples
    --------
    >>> matlab_stream_sentence(False)[:30]
    'The printed starts are not MAT'
    """
    if matches:
        return ("The printed starts are exactly MATLAB's legacy `rand(2,4)` stream (state 0) rounded to 4 digits, "
                "so the full-precision starts can be rebuilt;")
    return ("The printed starts are not MATLAB's legacy `rand(2,4)` stream (state 0) rounded to 4 digits, so the "
            "\"full MATLAB rand\" rows start from a different matrix than the thesis did;")


def second_start_sentence(thesis_outcome: str, outcome: str, iterations: int) -> str:
    """The second random start from its full-precision values against what the thesis reports."""
    said = (", as the thesis says" if outcome == thesis_outcome
            else f", not the {thesis_outcome} the thesis reports")
    return f"from the full-precision values the second start {outcome_phrase(outcome)} in {iterations} iterations{said}"


def rounding_sentence(counts: Mapping[str, int], half_width: float) -> str:
    """How the outcome varies over starts perturbed within the rounding of the printed entries.

    Examples
    --------
    >>> print(rounding_sentence({"stabilizing optimum": 60, "no convergence": 0}, 5e-5))
    All 60 starts drawn within ±5e-05 of the printed entries gave the stabilizing optimum: the digits
    the thesis did not print do not change the outcome.
    >>> rounding_sentence({"stabilizing optimum": 33, "non-stabilizing fixed point": 27}, 5e-5)[:45]
    'The outcome depends on the digits the thesis '
    """
    total = sum(counts.values())
    seen = {k: v for k, v in counts.items() if v}
    if len(seen) <= 1:
        only = next(iter(seen), "nothing")
        return (f"All {total} starts drawn within ±{half_width:g} of the printed entries gave the {only}: the "
                "digits the thesis did not print do not change the outcome.")
    parts = join_names([f"{v} did not converge" if k == "no convergence" else f"{v} reached the {k}"
                        for k, v in seen.items()])
    return (f"The outcome depends on the digits the thesis did not print: of {total} starts drawn within "
            f"±{half_width:g} of the printed entries, {parts}. Which fixed point the iteration finds is not "
            "determined by the start as printed.")


def margin_rays_sentence(count: int, angles: Sequence[float], distances: Sequence[float]) -> str:
    """Rays ended by the stability margin (see :func:`mancal.analysis.region.margin_limited`).

    Examples
    --------
    >>> margin_rays_sentence(0, [], [])
    ''
    >>> margin_rays_sentence(2, [-90.125, -90.0], [1.4e7, 8.8e7])[:38]
    ' 2 rays, at angles -90.125° to -90°, e'
    >>> margin_rays_sentence(1, [-90.0], [4e6]).endswith("the margin, not the plant, ends that ray.")
    True
    """
    if count == 0:
        return ""
    if count == 1:
        where = f" 1 ray, at {angles[0]:g}°, ends at distance {distances[0]:.2g}"
    else:
        where = (f" {count} rays, at angles {min(angles):g}° to {max(angles):g}°, end at distances "
                 f"{min(distances):.2g} to {max(distances):.2g}")
    return (where + ", where the loop is still stable in exact arithmetic (at twice the distance too) but its "
            "slowest eigenvalue lies within the stability margin `100 n eps ||A_F||_F` of zero: the margin, "
            f"not the plant, ends {'that ray' if count == 1 else 'those rays'}.")


def landscape_sentence(grid_shape: tuple[int, int], grid_min: float, optimum: float) -> str:
    """The grid's smallest cost against the certified optimum.

    Examples
    --------
    >>> landscape_sentence((3, 4), 2.0, 1.0)
    'On a 3x4 grid the smallest tr(P)/n is 2, against 1 at the certified optimum: no grid point beats it.'
    >>> landscape_sentence((3, 4), 0.5, 1.0).endswith("(the certificate is local).")
    True
    """
    head = (f"On a {grid_shape[0]}x{grid_shape[1]} grid the smallest tr(P)/n is {grid_min:.6g}, against "
            f"{optimum:.6g} at the certified optimum: ")
    if not math.isfinite(grid_min):
        return head.replace(" is nan", " does not exist (no grid point stabilizes)") + "nothing to compare."
    return head + ("no grid point beats it." if grid_min >= optimum * (1 - 1e-12)
                   else "**a grid point beats it** (the certificate is local).")


def random_starts_sentence(runs: Mapping[str, Mapping[str, object]], optimum: Sequence[float]) -> str:
    """What the fixed point and the NLP reach from the random starts.

    Parameters
    ----------
    runs : mapping start name -> {"fixed_point_converged", "fixed_point_stabilizing",
        "nlp_stabilizing", "nlp_at_optimum"} (bools)
    optimum : (p, d) of the Case II optimum

    Examples
    --------
    >>> runs = {"r1": dict(fixed_point_converged=True, fixed_point_stabilizing=False,
    ...                    nlp_stabilizing=True, nlp_at_optimum=True)}
    >>> random_starts_sentence(runs, (-3.6959, -4.3791))[:50]
    'From r1 the fixed point converges to a non-stabili'
    """
    bad = [k for k, r in runs.items() if r["fixed_point_converged"] and not r["fixed_point_stabilizing"]]
    out = []
    if bad:
        out.append(f"From {join_names(bad)} the fixed point converges to a non-stabilizing gain: it lies outside "
                   "the region, where the Lyapunov equations the iteration solves still have a solution but the "
                   "cost of that gain is infinite.")
    at_opt = [k for k, r in runs.items() if r["nlp_stabilizing"] and r["nlp_at_optimum"]]
    other = [k for k, r in runs.items() if r["nlp_stabilizing"] and not r["nlp_at_optimum"]]
    failed = [k for k, r in runs.items() if not r["nlp_stabilizing"]]
    if at_opt:
        out.append(f"From {join_names(at_opt)} the NLP ends at the Case II optimum "
                   f"({optimum[0]:.4f}, {optimum[1]:.4f}), stabilizing the start first where it is not.")
    if other:
        out.append(f"From {join_names(other)} the NLP ends at a stabilizing gain other than the Case II optimum.")
    if failed:
        out.append(f"From {join_names(failed)} the NLP does **not** end at a stabilizing gain.")
    return " ".join(out)


def ripple_sentence(drift: Sequence[str], over_bias: Sequence[str], over_at_start: Sequence[str]) -> str:
    """What the ``2w`` ripple of the control gain does to the responses on [5.4].

    Parameters
    ----------
    drift : laws whose displacement on [5.4] grows past its start before decaying
    over_bias : laws whose command on [5.4] exceeds the bias current at some time
    over_at_start : laws whose command exceeds the bias already at ``t = 0``

    Examples
    --------
    >>> ripple_sentence(["lqr"], ["lqr"], [])
    'For lqr the rotor first drifts outward (|x1| grows past its start), and for lqr the command exceeds the bias.'
    >>> ripple_sentence([], [], [])
    "No law's rotor drifts outward on [5.4], and no command exceeds the bias."
    """
    if drift:
        first = f"For {join_names(drift)} the rotor first drifts outward (|x1| grows past its start)"
    else:
        first = "No law's rotor drifts outward on [5.4]"
    later = [law for law in over_bias if law not in over_at_start]
    if over_bias:
        second = f"for {join_names(over_bias)} the command exceeds the bias"
        if over_at_start:
            second += f" ({join_names(over_at_start)} already at `t = 0`" + (
                f", {join_names(later)} only on [5.4])" if later else ")")
    else:
        second = "no command exceeds the bias"
    return f"{first}, and {second}."


def floquet_sentence(max_abs: Mapping[str, float]) -> str:
    """Floquet stability at the nominal ``w``: which laws have every multiplier inside the unit circle.

    Examples
    --------
    >>> floquet_sentence({"lqr": 0.15, "pd2p": 1.2})
    'At the nominal w, lqr is Floquet-stable (largest |mu| 0.15); pd2p is **not** (largest |mu| 1.2).'
    """
    stable = [k for k, v in max_abs.items() if v < 1]
    unstable = [k for k, v in max_abs.items() if not v < 1]
    parts = []
    if stable:
        verb = "is" if len(stable) == 1 else "are"
        parts.append(f"{join_names(stable)} {verb} Floquet-stable (largest |mu| "
                     f"{max(max_abs[k] for k in stable):.3g})")
    if unstable:
        verb = "is" if len(unstable) == 1 else "are"
        parts.append(f"{join_names(unstable)} {verb} **not** (largest |mu| {max(max_abs[k] for k in unstable):.3g})")
    return "At the nominal w, " + "; ".join(parts) + "."


def zone_sentence(worst: Mapping[str, str]) -> str:
    """The worst ISO 14839-3 zone of each law.

    Examples
    --------
    >>> zone_sentence({"lqr": "A", "lqrd": "A"})
    'Every channel of lqr and lqrd is in zone A.'
    >>> zone_sentence({"lqr": "A", "pd2p": "C"})
    'Worst zone: lqr zone A, pd2p zone C.'
    """
    zones = set(worst.values())
    if len(zones) == 1:
        return f"Every channel of {join_names(list(worst))} is in zone {zones.pop()}."
    return "Worst zone: " + ", ".join(f"{k} zone {v}" for k, v in worst.items()) + "."
