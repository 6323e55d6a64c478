"""`DIR/report.html`: one self-contained page describing a finished run folder.

Built from the folder's files only (summary.json, the trajectory sidecars and CSVs, the gains
sidecars, params.toml, plant_params.toml, the figure PNGs and, when present, montecarlo.json +
figure_montecarlo.png), so it can be rebuilt for any old run. Sections: result, the transition
table (cost, durations, limit use, tracking errors, success), the paper's Figures 8-11 from this
run (8 and 9 drawn here from the trajectory files; 10 and 11 are the run's PNGs), robustness,
the parameters, the controller weights and the provenance. Figures are embedded as base64 PNG;
there is no script, no stylesheet link and no network reference: it opens from disk anywhere.
The page is written atomically (complete or absent).
"""

from __future__ import annotations

import base64
import html
import io
import json
import platform
from collections.abc import Callable
from pathlib import Path

from rdip import __version__
from rdip.core.errors import RdipError
from rdip.core.fileio import atomic_write_text
from rdip.core.params import Params
from rdip.feedforward.files import read_trajectory

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif;
       margin: 1.5em auto; max-width: 1250px; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.88em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.55em; text-align: right; }
th { background: #f0f0f3; } td.l, th.l { text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
.ok { color: #0a7d28; font-weight: 600; } .bad { color: #c0161b; font-weight: 600; }
.banner { padding: 0.6em 1em; border-radius: 6px; font-size: 1.05em; margin: 0.8em 0; }
.banner.ok { background: #e3f6e8; } .banner.bad { background: #fde5e5; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #e0e0e0; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.3em; }
.note { color: #555; font-size: 0.9em; } code { background: #f3f3f3; padding: 0 0.2em; }
"""


def _e(v) -> str:
    return html.escape(str(v))


def _table(head: list[str], rows: list[list], left: tuple[int, ...] = (), tid: str = "") -> str:
    """An HTML table; cells are escaped unless given as ('raw', html)."""

    def cell(tag, i, v):
        cls = ' class="l"' if i in left else ""
        text = v[1] if isinstance(v, tuple) and v[0] == "raw" else _e(v)
        return f"<{tag}{cls}>{text}</{tag}>"

    ident = f' id="{tid}"' if tid else ""
    out = [f"<table{ident}>", "<tr>" + "".join(cell("th", i, h) for i, h in enumerate(head))]
    for r in rows:
        out.append("<tr>" + "".join(cell("td", i, v) for i, v in enumerate(r)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _png_data_uri(data: bytes) -> str:
    if not data.startswith(PNG_SIGNATURE):
        raise RdipError("not a PNG image")
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _figure(fid: str, data: bytes | None, caption: str, missing: str = "") -> str:
    if data is None:
        return f'<p class="note" id="{fid}-missing">{_e(caption)}: {_e(missing)}</p>'
    return (
        f'<figure id="{fid}"><img alt="{_e(caption)}" src="{_png_data_uri(data)}">'
        f"<figcaption>{_e(caption)}</figcaption></figure>"
    )


def _fig_png(fig, dpi: int = 100) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _read_png(path: Path) -> bytes | None:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    return data if data.startswith(PNG_SIGNATURE) else None


def _load_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except json.JSONDecodeError as e:
        raise RdipError(f"{path}: not valid JSON ({e})") from None


def _f(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def _ok(flag: bool) -> tuple[str, str]:
    return ("raw", '<span class="ok">yes</span>' if flag else '<span class="bad">NO</span>')


# ---- sections ----------------------------------------------------------------------------------


def _transition_table(summary: dict, sidecars: dict[int, dict]) -> str:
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
                _f(s.get("catalogue_T"), ".3f"),
                _f(s.get("cost"), ".2f"),
                f"{s.get('transcription', '-')} / {s.get('n_segments', '-')}",
                _f(use.get("theta"), ".1f"),
                _f(use.get("theta_dot"), ".1f"),
                _f(use.get("u"), ".1f"),
                f"{m['max_abs_alpha_error_rad']:.3f}",
                f"{m['max_abs_beta_error_rad']:.3f}",
                f"{m['last_second_max_error_rad']:.4f}",
                f"{m['peak_abs_theta_rad']:.3f}",
                f"{m['peak_abs_u']:.1f}",
                _ok(m["success"]),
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
        f"{_e(summary.get('success_rule', '-'))}.</p>"
    )
    return _table(head, rows, left=(1, 6), tid="transitions") + note


def _percent(v, fmt: str) -> str:
    return "-" if v is None else format(100 * v, fmt)


def _gains_table(summary: dict) -> str:
    rows = [
        [
            g["number"],
            f"{g['max_abs_K_d']:.0f}",
            f"{g['t_max_abs_K_d']:.3f}",
            f"{g['max_eig_P_d']:.3g}",
            _percent(g.get("discrete_vs_continuous_median_rel"), ".2f"),
            _percent(g.get("discrete_vs_continuous_max_rel"), ".1f"),
        ]
        for g in summary.get("gains", [])
    ]
    head = ["#", "max |K_d|", "at t [s]", "max eig P_d", "K_d vs K_c median [%]", "max [%]"]
    return _table(head, rows, tid="gains")


def _params_table(params: Params, plant: Params | None) -> str:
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
    return _table([*head, "meaning"], rows, left=(0, 2, len(head)), tid="parameters")


def _montecarlo_section(run_dir: Path, mc: dict | None) -> str:
    if mc is None:
        return (
            '<p class="note" id="robustness-absent">No robustness study in this folder '
            "(run <code>rdip montecarlo --out DIR</code> into the run folder, then rebuild the "
            "report).</p>"
        )
    levels = mc["levels_percent"]
    numbers = mc["transitions"]
    rows = [
        [f"±{p:g} %"] + [f"{100 * r:.0f}" for r in mc["success_rate"][i]]
        for i, p in enumerate(levels)
    ]
    table = _table(["perturbation"] + [str(n) for n in numbers], rows, tid="montecarlo")
    below = mc.get("first_level_below_95_percent")
    verdict = (
        f"first level where a transition drops below 95 %: ±{below:g} %"
        if below is not None
        else "no transition dropped below 95 % at the levels tried"
    )
    png = _read_png(run_dir / "figure_montecarlo.png")
    if png is None:
        import numpy as np

        from rdip.viz.experiment import figure_montecarlo

        png = _fig_png(figure_montecarlo(levels, np.asarray(mc["success_rate"])))
    text = (
        f"<p>{mc['trials']} seeded tours per level (seed {mc.get('seed', '-')}), every physical "
        "parameter of the simulated rig drawn uniformly within ±P % of nominal; the controller "
        f"is designed once for the nominal model (parameters {_e(mc.get('params_hash', '-'))}). "
        f"Success rate [%] per transition; {_e(verdict)}.</p>"
    )
    return text + table + _figure("figure-montecarlo", png, "Success rate per transition")


def _provenance(summary: dict, sidecars: dict[int, dict], gains_meta: dict | None) -> str:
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
        ["seed of the rig's mismatch", summary.get("seed", "-")],
        ["fault", summary.get("fault") or "none"],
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
                _f(sol.get("solve_time_s"), ".3f"),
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
        _table(["item", "value"], facts, left=(0, 1), tid="provenance")
        + "<p>Feedforward solves (from the trajectory sidecars):</p>"
        + _table(head, rows, left=(1, 2, 3, 4), tid="solvers")
    )


# ---- the page ----------------------------------------------------------------------------------


def build_report(run_dir: Path, progress: Callable[[str], None] | None = None) -> str:
    """The report of `run_dir` as an HTML string (nothing written)."""
    from rdip.viz.feedforward import figure_inputs, figure_states

    say = progress or (lambda _m: None)
    run_dir = Path(run_dir)
    summary = _load_json(run_dir / "summary.json")
    if summary is None:
        raise RdipError(f"{run_dir / 'summary.json'}: missing (is this a finished run folder?)")
    params = Params.from_toml(run_dir / "params.toml")
    plant_path = run_dir / "plant_params.toml"
    plant = Params.from_toml(plant_path) if plant_path.exists() else None
    numbers = [int(m["number"]) for m in summary["transitions"]]
    say(f"report: reading {len(numbers)} trajectories")
    stored = {n: read_trajectory(run_dir / f"transition_{n:02d}.csv", params) for n in numbers}
    sidecars = {n: s.meta for n, s in stored.items()}
    gains_meta = _load_json(run_dir / f"transition_{numbers[0]:02d}_gains.json")

    say("report: drawing figures 8 and 9 from the trajectory files")
    n8 = 11 if 11 in stored else numbers[0]
    fig8 = _fig_png(figure_states(stored[n8]))
    fig9 = _fig_png(figure_inputs([stored[n] for n in numbers]))
    fig10 = _read_png(run_dir / "figure10_gains.png")
    fig11 = _read_png(run_dir / "figure11_tour.png")
    n10 = 11 if 11 in numbers else numbers[0]

    ok = sum(bool(m["success"]) for m in summary["transitions"])
    starts = [m["start_s"] for m in summary["transitions"]]
    tour_s = starts[-1] + (starts[1] - starts[0] if len(starts) > 1 else starts[0])
    success = bool(summary.get("success"))
    profile = summary.get("profile", {}).get("name", "?")
    fault = summary.get("fault")
    title = f"rdip run report: {ok}/{len(numbers)} transitions succeeded"
    banner = (
        f'<div class="banner {"ok" if success else "bad"}" id="result">'
        f"{'Success' if success else 'Failure'}: {ok} of {len(numbers)} transitions reached "
        f"their target on the simulated rig (profile '{_e(profile)}', seed "
        f"{_e(summary.get('seed', '-'))})" + (f"; fault: {_e(fault)}" if fault else "") + ".</div>"
    )
    tq = (gains_meta or {}).get("Q")
    weights = [
        ["TVLQR tracking Q (diagonal)", str(tq) if tq else "-"],
        ["TVLQR tracking R", str((gains_meta or {}).get("R", "-"))],
        ["TVLQR terminal H", (gains_meta or {}).get("H", "-")],
        ["control law", "u = u* − K(t) (x − x*), 1 kHz, α/β errors wrapped into [−π, π)"],
    ]
    mc = _load_json(run_dir / "montecarlo.json")
    body = [
        f"<h1>{_e(title)}</h1>",
        f'<p class="note">Parameters {_e(params.content_hash())}; run written by rdip '
        f"{_e(summary.get('rdip_version', '?'))}. Rotary double inverted pendulum: "
        f"{tour_s:g} s tour of {len(numbers)} transitions (Ju, Lee, Lee, Mathematics 2025, 13, "
        "640). The page is built from the run folder's files only and opens from disk.</p>",
        banner,
        '<h2 id="sec-transitions">Transitions</h2>',
        _transition_table(summary, sidecars),
        '<h2 id="sec-figures">The paper\'s Figures 8–11 from this run</h2>',
        _figure(
            "figure8",
            fig8,
            f"Figure 8: states and input of transition {n8} (feedforward; limits dashed)",
        ),
        _figure("figure9", fig9, "Figure 9: feedforward input u*(t) of every transition"),
        _figure(
            "figure10",
            fig10,
            f"Figure 10: time-varying LQ gains K(t) of transition {n10}",
            "figure10_gains.png is missing from the run folder",
        ),
        _figure(
            "figure11",
            fig11,
            "Figure 11: the tour, reference (solid) against the closed loop on the simulated rig "
            "(dotted); transitions shaded",
            "figure11_tour.png is missing from the run folder",
        ),
        '<h2 id="sec-robustness">Robustness</h2>',
        _montecarlo_section(run_dir, mc),
        '<h2 id="sec-parameters">Parameters</h2>',
        _params_table(params, plant),
        "<p>Controller weights:</p>",
        _table(["item", "value"], weights, left=(0, 1), tid="weights"),
        "<p>Time-varying LQ gains (discrete = what the controller runs; continuous = DRE):</p>",
        _gains_table(summary),
        '<h2 id="sec-provenance">Provenance</h2>',
        _provenance(summary, sidecars, gains_meta),
    ]
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{_e(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def write_report(
    run_dir: Path, out_path: Path, progress: Callable[[str], None] | None = None
) -> None:
    """Build the report of the run folder `run_dir` and write it to `out_path` atomically (an
    interrupted build leaves no file and no temporary)."""
    text = build_report(Path(run_dir), progress)
    atomic_write_text(Path(out_path), text)
