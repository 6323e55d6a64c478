"""The sections of `report.html` (rdip.experiment.report.page): each a function of the run folder's
data (already read and checked by rdip.experiment.records) returning HTML. A figure the summary
lacks, or holds as anything but a number (a folder of an older rdip), is shown as '-'."""

from __future__ import annotations

import json
import math
import platform

from rdip._version import __version__
from rdip.core.params import Params
from rdip.experiment.report import html as H


def _num(d: dict, key: str, fmt: str) -> str:
    """d[key] formatted, or '-' when it is absent or no finite number."""
    v = d.get(key)
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    return format(v, fmt) if ok else "-"


def transition_table(summary: dict, sidecars: dict[int, dict]) -> str:
    rows = []
    for m in summary["transitions"]:
        s = sidecars.get(m["number"], {})
        tr = s.get("transition", {})
        use = s.get("verification", {}).get("limit_use_percent", {})
        T = tr.get("T", m["duration_s"])
        rows.append(
            [
                m["number"],
                f"{tr.get('start', '?')} → {tr.get('end', '?')}",
                f"{m['start_s']:.3f}",
                f"{T:.3f}",
                H.num(s.get("catalogue_T"), ".3f"),
                H.num(s.get("energy"), ".2f"),
                f"{s.get('transcription', '-')} / {s.get('n_segments', '-')}",
                H.num(use.get("theta"), ".1f"),
                H.num(use.get("theta_dot"), ".1f"),
                H.num(use.get("u"), ".1f"),
                _num(m, "max_abs_alpha_error_rad", ".3f"),
                _num(m, "max_abs_beta_error_rad", ".3f"),
                _num(m, "last_second_max_error_rad", ".4f"),
                _num(m, "peak_abs_theta_rad", ".3f"),
                _num(m, "peak_abs_u", ".1f"),
                H.ok_cell(m["success"]),
            ]
        )
    head = [
        "#",
        "from → to",
        "start [s]",
        "T [s]",
        "T catalogue [s]",
        "J = ∫u² dt [rad²/s³]",
        "transcription / N",
        "|θ| use [%]",
        "|θ̇| use [%]",
        "|u| use [%]",
        "max |α−α*| [rad]",
        "max |β−β*| [rad]",
        "last-1 s error [rad]",
        "peak |θ| [rad]",
        "peak |u| [rad/s²]",
        "success",
    ]
    note = (
        '<p class="note">Limit use: peak of the feedforward over its limit. Tracking errors: '
        "simulated rig (true state) against the reference during the transition. Success rule: "
        f"{H.esc(summary.get('success_rule', '-'))}.</p>"
    )
    return H.table(head, rows, left=(1, 6), tid="transitions") + note


def gains_table(summary: dict) -> str:
    rows = [
        [
            g.get("number", "-"),
            _num(g, "max_abs_K_d", ".0f"),
            _num(g, "t_max_abs_K_d", ".3f"),
            _num(g, "max_eig_P_d", ".3g"),
            H.percent(g.get("discrete_vs_continuous_median_rel"), ".2f"),
            H.percent(g.get("discrete_vs_continuous_max_rel"), ".1f"),
        ]
        for g in summary.get("gains", [])
        if isinstance(g, dict)
    ]
    head = ["#", "max |K_d|", "at t [s]", "max eig P_d", "K_d vs K_c median [%]", "max [%]"]
    return H.table(head, rows, tid="gains")


def params_table(params: Params, plant: Params | None) -> str:
    rows = []
    for name, unit, doc in Params.fields():
        v = getattr(params, name)
        row = [name, f"{v:.6g}", unit]
        if plant is not None:
            pv = getattr(plant, name)
            rel = f"{100 * (pv / v - 1):+.2f}" if v else "-"
            row += [f"{pv:.6g}", rel]
        rows.append([*row, doc])
    head = ["field", "controller model", "unit"]
    if plant is not None:
        head += ["simulated rig", "rig vs model [%]"]
    return H.table([*head, "meaning"], rows, left=(0, 2, len(head)), tid="parameters")


def montecarlo_section(mc: dict | None, png: bytes | None) -> str:
    """The robustness study of montecarlo.json; `png` its figure (drawn here when None)."""
    if mc is None:
        return (
            '<p class="note" id="robustness-absent">No robustness study in this folder '
            "(<code>rdip montecarlo --out DIR</code> with DIR the run folder adds one and "
            "rebuilds this page).</p>"
        )
    levels = mc["levels_percent"]
    numbers = mc["transitions"]
    rows = [
        [f"±{p:g} %"] + [f"{100 * r:.0f}" for r in mc["success_rate"][i]]
        for i, p in enumerate(levels)
    ]
    rates = H.table(["perturbation"] + [str(n) for n in numbers], rows, tid="montecarlo")
    below = mc.get("first_level_below_95_percent")
    verdict = (
        f"first level where a transition drops below 95 %: ±{below:g} %"
        if below is not None
        else "no transition dropped below 95 % at the levels tried"
    )
    if png is None:
        import numpy as np

        from rdip.viz.experiment import figure_montecarlo

        png = H.fig_png(figure_montecarlo(levels, np.asarray(mc["success_rate"])))
    text = (
        f"<p>{mc['trials']} seeded tours per level (seed {mc.get('seed', '-')}), every physical "
        "parameter of the simulated rig drawn uniformly within ±P % of nominal; the controller "
        f"is designed once for the nominal model (parameters {H.esc(mc.get('params_hash', '-'))}). "
        f"Success rate [%] per transition; {H.esc(verdict)}.</p>"
    )
    return text + rates + H.figure("figure-montecarlo", png, "Success rate per transition")


def robustness_section(doc: dict, pngs: dict[str, bytes | None]) -> str:
    """The per-axis robustness benchmark of robustness.json (`rdip robustness`): the axes'
    scores and tolerances, the overall score, the parameters one by one, and its figures
    (`pngs`: by runfolder name; one that is missing is drawn here from the file)."""
    from rdip.experiment.records import robustness as rrb
    from rdip.viz import robustness as V

    def tol(d: dict, unit: str) -> str:
        t = d.get("tolerance")
        if t is None:
            return "none"
        return f"{'≥ ' if d.get('tolerance_at_end') else ''}±{t:g} {unit}"

    rows = [
        [
            a["name"],
            a.get("label", "-"),
            f"{a['levels'][0]:g} … {a['levels'][-1]:g} {a.get('unit', '')} ({len(a['levels'])})",
            a.get("trials", "-"),
            f"{a['score']:.3f}",
            tol(a, a.get("unit", "")),
        ]
        for a in doc["axes"]
    ]
    table = H.table(
        ["axis", "what", "levels", "trials per level", "score", "tolerance"],
        rows,
        left=(0, 1, 2),
        tid="robustness-axes",
    )
    design = doc.get("settings", {}).get("design") or {}
    n = len(doc["axes"])
    over = "the 7 axes" if n == 7 else f"{n} axes ({', '.join(doc.get('axes_run', []))})"
    text = (
        f'<p id="robustness-score"><b>Score {doc["score"]:.3f}</b>: the mean over {H.esc(over)} '
        "of each axis's mean success rate over its levels, transitions and trials. Each "
        "transition is flown on its own (a hold, the transition, the hold to the end of its "
        "cycle; the tour's success rule) with one imperfection changed and everything else the "
        "nominal rig; the controller keeps its nominal design. Tolerance: the largest range "
        "around nominal in which every level succeeded on every transition (≥: nothing failed "
        f"in the sweep). Seed {H.esc(doc.get('seed', '-'))}, parameters "
        f"{H.esc(doc.get('params_hash', '-'))}, design {H.esc(design.get('name', '-'))} "
        f"({H.esc(design.get('content_hash', '-'))}); docs/reference/robustness.md."
        + (
            " <b>--quick</b>: three levels per axis, one trial: a smoke test."
            if doc.get("quick")
            else ""
        )
        + "</p>"
    )
    par = next((a for a in doc["axes"] if a.get("parameters")), None)
    ptable = ""
    if par is not None:
        prow = []
        for name, p in par["parameters"].items():
            bad = p.get("unphysical_levels", [])
            flown = [v for v in par["levels"] if v not in bad]
            span = f"{flown[0]:g} … {flown[-1]:g} %" if flown else "-"
            prow.append([name, span, f"{p['score']:.3f}", tol(p, "%")])
        ptable = "<p>Each parameter alone (levels that are no rigid body are not flown):</p>" + (
            H.table(
                ["parameter", "levels flown", "score", "tolerance"],
                prow,
                left=(0, 1),
                tid="robustness-parameters",
            )
        )
    captions = (
        "Success rate versus level, one panel per axis (nominal dashed)",
        "Success rate per transition and level, one heat map per axis",
        "Success rate per parameter and level (mean over the transitions)",
    )
    draws = (V.figure_levels, V.figure_transitions, V.figure_parameters)
    figs = []
    for name, caption, draw in zip(rrb.FIGURES, captions, draws, strict=True):
        png = pngs.get(name) or H.fig_png(draw(doc))
        figs.append(H.figure(name.removesuffix(".png").replace("_", "-"), png, caption))
    return text + table + ptable + "".join(figs)


def _design_text(summary: dict) -> str:
    """The design a run flew and its feedforward's energy price (docs/reference/design.md)."""
    d = summary.get("design")
    if not isinstance(d, dict):
        return "paper (a run from before design files)"
    text = f"{d.get('name', '-')} ({summary.get('design_hash', '-')})"
    price = summary.get("feedforward_price")
    if price:
        per = ", ".join(f"{r['number']}: {r['price_percent']:+.1f} %" for r in price)
        text += f"; feedforward energy against the energy-optimal solutions: {per}"
    return text


def provenance(summary: dict, sidecars: dict[int, dict], gains_meta: dict | None) -> str:
    import casadi
    import matplotlib
    import numpy as np
    import scipy

    t = summary.get("timings", {})
    facts = [
        ["rdip version of the run", summary.get("rdip_version", "-")],
        ["rdip version of this report", __version__],
        ["parameter hash (controller model)", summary.get("params_hash", "-")],
        ["parameter hash (simulated rig)", summary.get("plant_params_hash", "-")],
        ["plant profile", json.dumps(summary.get("profile", {}))],
        ["design", _design_text(summary)],
        ["seed of the rig's mismatch", summary.get("seed", "-")],
        ["fault", fault_text(summary.get("fault"))],
        [
            "timings",
            ", ".join(f"{k} {v:.2f}" for k, v in t.items() if isinstance(v, int | float)) or "-",
        ],
        ["TVLQR gains", (gains_meta or {}).get("source", "-")],
        [
            "report built with",
            f"Python {platform.python_version()}, NumPy {np.__version__}, SciPy "
            f"{scipy.__version__}, Matplotlib {matplotlib.__version__}, CasADi "
            f"{casadi.__version__}",
        ],
    ]
    rows = []
    for n in sorted(sidecars):
        s = sidecars[n]
        sol = s.get("solver", {})
        rows.append(
            [
                n,
                f"{sol.get('name', '-')} {sol.get('version', '(version not recorded)')}",
                sol.get("linear_solver", "-"),
                sol.get("via", "-"),
                sol.get("status", "-"),
                sol.get("iterations", "-"),
                H.num(sol.get("solve_time_s"), ".3f"),
                s.get("rdip_version", "-"),
                s.get("params", {}).get("hash", "-"),
                s.get("cache_key", "-"),
            ]
        )
    head = [
        "#",
        "NLP solver",
        "linear solver",
        "via",
        "status",
        "iterations",
        "final solve [s]",
        "rdip",
        "parameter hash",
        "cache key",
    ]
    return (
        H.table(["item", "value"], facts, left=(0, 1), tid="provenance")
        + "<p>Feedforward solves (from the trajectory sidecars):</p>"
        + H.table(head, rows, left=(1, 2, 3, 4), tid="solvers")
    )


def fault_reason(fault) -> str:
    """The reason of a summary's fault: a safe-stop record, or an older run's plain string."""
    return str(fault.get("reason", "-")) if isinstance(fault, dict) else str(fault)


def fault_text(fault) -> str:
    """One line on the fault and the safe stop (rdip.experiment.flight.loop.fault_record)."""
    if not fault:
        return "none"
    if not isinstance(fault, dict):
        return str(fault)

    def num(key: str, fmt: str) -> str:
        v = fault.get(key)
        return format(v, fmt) if isinstance(v, int | float) else "-"

    rest = (
        f"arm at rest at t = {num('at_rest_s', '.3f')} s"
        if fault.get("at_rest_s") is not None
        else "arm not at rest when the run ended"
    )
    return (
        f"{fault_reason(fault)}; found at t = {num('time_s', '.3f')} s, brake from "
        f"{num('brake_start_s', '.3f')} s, {rest}; peak |θ| after the fault "
        f"{num('peak_abs_theta_after_fault_rad', '.3f')} rad (limit + margin "
        f"{num('theta_limit_rad', 'g')} rad), arm rate from {fault.get('arm_rate_source', '-')}"
    )


def link_section(doc: dict, png: bytes | None) -> str:
    """A run over a link (`rdip hil`): the rig's handshake, the frames, the host's loop
    latency and how the run ended, from link_timing.json; `png` its latency figure."""
    rig = doc.get("rig", {})
    lat = doc.get("latency_us", {})
    stop = doc.get("stop")
    rows = [
        ["address", doc.get("address", "-")],
        [
            "rig",
            f"{'virtual' if rig.get('simulated') else 'hardware'}, "
            f"{'lockstep' if rig.get('lockstep') else 'real time'}, period "
            f"{rig.get('period_us', '-')} us, CPR {rig.get('cpr', '-')}, watchdog "
            f"{rig.get('watchdog_ms', '-')} ms",
        ],
        [
            "samples received / commands sent",
            f"{doc.get('samples', '-')} / {doc.get('commands', '-')}",
        ],
        [
            "frames lost / corrupt / out of order / late",
            " / ".join(
                str(doc.get(k, "-"))
                for k in ("frames_lost", "frames_corrupt", "frames_out_of_order", "frames_late")
            ),
        ],
        ["commands the rig missed (its deadline)", str(doc.get("rig_missed_commands", "-"))],
        ["host deadline misses (latency > period)", str(doc.get("host_deadline_misses", "-"))],
        [
            "host loop latency median / 99th / 99.9th percentile / max [us]",
            " / ".join(_num(lat, k, ".0f") for k in ("median", "p99", "p99_9", "max")),
        ],
        [
            "how it ended",
            "the tour was flown"
            if stop is None
            else f"stopped at t = {stop.get('time_s')} s by the {stop.get('by')}: "
            f"{stop.get('reason')}",
        ],
    ]
    fig = H.figure(
        "figure-link",
        png,
        "Host loop latency (a SAMPLE decoded to its COMMAND written) and the interval between "
        "SAMPLEs",
        "the latency figure is missing from the run folder",
    )
    return H.table(["item", "value"], rows, left=(0, 1), tid="link") + fig
