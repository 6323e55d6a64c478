"""`DIR/report.html`: one self-contained page describing a finished run folder.

Built from the folder's files only (read through rdip.experiment.records: the summary, the
trajectory sidecars and CSVs, the gains sidecars, the parameters, the figure PNGs and, when
present, the robustness study), so it can be rebuilt for any old run. Sections: result, the
transition table (cost, durations, limit use, tracking errors, success), the paper's Figures
8-11 from this run (8 and 9 drawn here from the trajectory files; 10 and 11 are the run's PNGs),
robustness (the Monte Carlo study, and the per-axis benchmark of `rdip robustness` when its
files are present), the parameters, the controller weights and the provenance. Figures 8 and 10
show the run's showcase transition. Figures are embedded as base64 PNG; there is no script, no
stylesheet link and no network reference: it opens from disk anywhere. The page is written
atomically (complete or absent). HTML helpers: report_html; sections: report_sections.

Every run file the page uses is checked first (rdip.experiment.records.run's `RunRecord`: the
folder's checksum manifest, then consistency): a changed or inconsistent file is refused with
RunFolderError naming it. A folder without a manifest (an older rdip, or the staging folder the
writer builds the page in before it signs it) is read with its consistency checks; the line
saying so goes to `progress`. The robustness studies' files are not checksum-checked (module
rdip.experiment.records); robustness.json is checked for its format and shapes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from rdip.core.fileio import atomic_write_text
from rdip.experiment.records import layout as rf
from rdip.experiment.records import montecarlo as rmc
from rdip.experiment.records import robustness as rrb
from rdip.experiment.records.layout import PNG_SIGNATURE
from rdip.experiment.records.robustness import read_robustness
from rdip.experiment.records.run import open_run
from rdip.experiment.report import html as H
from rdip.experiment.report import sections as S
from rdip.experiment.report.sections import fault_reason

__all__ = ["PNG_SIGNATURE", "build_report", "write_report"]


def build_report(run_dir: Path, progress: Callable[[str], None] | None = None) -> str:
    """The report of `run_dir` as an HTML string (nothing written)."""
    from rdip.viz.feedforward import figure_inputs, figure_states

    say = progress or (lambda _m: None)
    run = open_run(Path(run_dir), warn=say)
    summary, params = run.summary, run.params
    numbers = run.order
    say(f"report: reading {len(numbers)} trajectories")
    stored = {n: run.trajectory(n) for n in numbers}
    sidecars = {n: s.meta for n, s in stored.items()}
    first_gains = run.path / rf.gains_sidecar_name(numbers[0])
    gains_meta = run.gains_sidecar(numbers[0]) if first_gains.is_file() else None

    say("report: drawing figures 8 and 9 from the trajectory files")
    showcase = run.showcase_transition if run.showcase_transition in stored else numbers[0]
    fig8 = H.fig_png(figure_states(stored[showcase]))
    fig9 = H.fig_png(figure_inputs([stored[n] for n in numbers]))
    fig10 = run.figure(rf.FIGURE_GAINS)
    fig11 = run.figure(rf.FIGURE_TOUR)

    ok, total = run.n_succeeded, len(numbers)
    success = bool(summary.get("success"))
    profile = summary.get("profile", {}).get("name", "?")
    fault = summary.get("fault")
    title = f"rdip run report: {ok}/{total} transitions succeeded"
    link = rf.read_link_timing(run.path)
    where = (
        f"on the rig over the link {H.esc(link.get('address', '?'))}"
        if summary.get("plant") == "hil" and link is not None
        else f"on the simulated rig (profile '{H.esc(profile)}', seed "
        f"{H.esc(summary.get('seed', '-'))})"
    )
    banner = (
        f'<div class="banner {"ok" if success else "bad"}" id="result">'
        f"{'Success' if success else 'Failure'}: {ok} of {total} transitions reached "
        f"their target {where}"
        + (f"; fault: {H.esc(fault_reason(fault))}" if fault else "")
        + ".</div>"
    )
    tq = (gains_meta or {}).get("Q")
    weights = [
        ["TVLQR tracking Q (diagonal)", str(tq) if tq else "-"],
        ["TVLQR tracking R", str((gains_meta or {}).get("R", "-"))],
        ["TVLQR terminal H", (gains_meta or {}).get("H", "-")],
        ["control law", "u = u* − K(t) (x − x*), 1 kHz, α/β errors wrapped into [−π, π)"],
    ]
    mc = rmc.read_montecarlo(run.path)  # unchecked: `rdip montecarlo` rewrites it before this
    mc_png = rf.read_figure(run.path, rmc.FIGURE_MONTECARLO) if mc is not None else None
    link_png = rf.read_figure(run.path, rf.FIGURE_LINK) if link is not None else None
    rb = read_robustness(run.path)  # checked for shape, not checksum: as montecarlo.json
    rb_pngs = {n: rf.read_figure(run.path, n) for n in rrb.FIGURES} if rb else {}
    body = [
        f"<h1>{H.esc(title)}</h1>",
        f'<p class="note">Parameters {H.esc(params.content_hash())}; run written by rdip '
        f"{H.esc(summary.get('rdip_version', '?'))}. Rotary double inverted pendulum: "
        f"{run.tour_duration_s:g} s tour of {total} transitions (Ju, Lee, Lee, Mathematics 2025, "
        "13, 640). The page is built from the run folder's files only and opens from disk.</p>",
        banner,
        '<h2 id="sec-transitions">Transitions</h2>',
        S.transition_table(summary, sidecars),
        '<h2 id="sec-figures">The paper\'s Figures 8–11 from this run</h2>',
        H.figure(
            "figure8",
            fig8,
            f"Figure 8: states and input of transition {showcase} (feedforward; limits dashed)",
        ),
        H.figure("figure9", fig9, "Figure 9: feedforward input u*(t) of every transition"),
        H.figure(
            "figure10",
            fig10,
            f"Figure 10: time-varying LQ gains K(t) of transition {showcase}",
            f"{rf.FIGURE_GAINS} is missing from the run folder",
        ),
        H.figure(
            "figure11",
            fig11,
            "Figure 11: the tour, reference (solid) against the closed loop on the simulated rig "
            "(dotted); transitions shaded",
            f"{rf.FIGURE_TOUR} is missing from the run folder",
        ),
        *(
            ['<h2 id="sec-link">The link to the rig</h2>', S.link_section(link, link_png)]
            if link is not None
            else []
        ),
        '<h2 id="sec-robustness">Robustness</h2>',
        S.montecarlo_section(mc, mc_png),
        *(
            [
                '<h2 id="sec-robustness-benchmark">Robustness benchmark, per axis</h2>',
                S.robustness_section(rb, rb_pngs),
            ]
            if rb is not None
            else []
        ),
        '<h2 id="sec-parameters">Parameters</h2>',
        S.params_table(params, run.plant_params),
        "<p>Controller weights:</p>",
        H.table(["item", "value"], weights, left=(0, 1), tid="weights"),
        "<p>Time-varying LQ gains (discrete = what the controller runs; continuous = DRE):</p>",
        S.gains_table(summary),
        '<h2 id="sec-provenance">Provenance</h2>',
        S.provenance(summary, sidecars, gains_meta),
    ]
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{H.esc(title)}</title>\n<style>{H.CSS}</style>\n</head>\n<body>\n"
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


def write_folder_report(run_dir: Path) -> None:
    """(Re)write `run_dir`'s own report.html from its files."""
    write_report(Path(run_dir), Path(run_dir) / rf.REPORT)
