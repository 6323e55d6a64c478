"""Every bad input the project has met (and more of the same kinds), replayed through the `rdip`
command line in a fresh temporary folder; prints a Markdown table of what rdip said.

    .venv/bin/python scripts/bad_inputs.py   # the section 'Bad inputs' of docs/reference/reliability.md

Each case writes its input files (parameter files, catalogues, recordings, command files), runs
`rdip ARGS` there and records the exit code and stderr. Every case must exit with code 2 and one
line `rdip: error: ...` naming the file, field or option (tests/test_bad_inputs.py checks it).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

# ---- input files ---------------------------------------------------------------------------------


def params_file(**changes: str) -> str:
    """The paper's rig as a parameter file, with some values replaced by TOML literals."""
    from rdip.core.params import Params

    values = {n: repr(v) for n, v in Params().as_dict().items()}
    values.update(changes)
    return "".join(f"{n} = {v}\n" for n, v in values.items())


def catalogue_file(old: str, new: str) -> str:
    """The paper's catalogue with one line of transition 3 replaced."""
    text = resources.files("rdip").joinpath("data/transitions.toml").read_text()
    assert old in text, old
    return text.replace(old, new, 1)


def recording(
    n: int = 2000, alpha_amp: float = 0.3, sep: str = ",", decimal: str = ".", header: bool = True
) -> str:
    """A hanging free decay of pendulum 1 at 1 kHz (t,theta,alpha), in radians."""
    lines = [sep.join(("t", "theta", "alpha"))] if header else []
    for k in range(n):
        t = k * 1e-3
        alpha = -math.pi + alpha_amp * math.exp(-0.05 * t) * math.cos(7.3 * t)
        row = (f"{t:.3f}", "0", f"{alpha:.6f}")
        lines.append(sep.join(c.replace(".", decimal) for c in row))
    return "\n".join(lines) + "\n"


def edit_line(text: str, lineno: int, func: Callable[[str], str]) -> str:
    lines = text.splitlines()
    lines[lineno - 1] = func(lines[lineno - 1])
    return "\n".join(lines) + "\n"


def commands(u_at_5: float = 0.0) -> str:
    return "t,u\n" + "".join(f"{k / 1000:.3f},{u_at_5 if k == 5 else 0}\n" for k in range(1000))


@dataclass(frozen=True)
class Case:
    """One bad input: `args` of `rdip` run in a folder holding `files` (name: text or bytes),
    `folders`, `fifos` (named pipes) and `links` (name: target), with `env` set (relative paths
    taken in the folder)."""

    case: str
    args: tuple[str, ...]
    files: dict[str, str | bytes] = field(default_factory=dict)
    folders: tuple[str, ...] = ()
    fifos: tuple[str, ...] = ()
    links: dict[str, str] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)

    def lay_out(self, folder: Path) -> None:
        """Make the case's inputs in `folder`."""
        for name in self.folders:
            (folder / name).mkdir(parents=True, exist_ok=True)
        for name, content in self.files.items():
            data = content if isinstance(content, bytes) else content.encode()
            (folder / name).write_bytes(data)
        for name in self.fifos:
            os.mkfifo(folder / name)
        for name, target in self.links.items():
            (folder / name).symlink_to(target)


def with_column(text: str, name: str, value: str = "0") -> str:
    """A CSV with one more column `name`, `value` on every line."""
    lines = text.splitlines()
    return "\n".join([f"{lines[0]},{name}"] + [f"{ln},{value}" for ln in lines[1:]]) + "\n"


def design_file(body: str) -> str:
    return f'format = "rdip-design"\nversion = 1\n{body}\n'


GOOD = recording()
IDENTIFY = ("--pendulum", "1", "--mass", "0.187", "--com", "0.072", "--out", "rig.toml")

CASES: tuple[Case, ...] = (
    # ---- design files (rdip.design) ----
    Case("design: unknown name", ("run", "--design", "fastest", "--out", "o")),
    Case(
        "design: a margin of 90 %",
        ("run", "--design", "d.toml", "--out", "o"),
        {"d.toml": 'format = "rdip-design"\nversion = 1\n[feedforward]\nu_margin = 0.9\n'},
    ),
    Case(
        "design: an unknown key",
        ("montecarlo", "--design", "d.toml", "--trials", "1"),
        {"d.toml": 'format = "rdip-design"\nversion = 1\n[tracking]\nqq = [1]\n'},
    ),
    Case(
        "design: not a design file",
        ("tune", "--design", "d.toml", "--out", "t.toml"),
        {"d.toml": "M1 = 0.1\n"},
    ),
    # ---- parameter files: physically plausible ranges (rdip.core.params) ----
    Case(
        "pendulum 1e300 m long",
        ("equilibria", "--params", "p.toml"),
        {"p.toml": params_file(l1="1e300")},
    ),
    Case(
        "friction 1e300", ("equilibria", "--params", "p.toml"), {"p.toml": params_file(c1="1e300")}
    ),
    Case("g = 1e-300", ("equilibria", "--params", "p.toml"), {"p.toml": params_file(g="1e-300")}),
    Case("mass of 1e6 kg", ("params", "--params", "p.toml"), {"p.toml": params_file(M1="1e6")}),
    Case("length of 1e-9 m", ("params", "--params", "p.toml"), {"p.toml": params_file(L1="1e-9")}),
    Case(
        "inertia in kg cm^2 (x 1e4)",
        ("params", "--params", "p.toml"),
        {"p.toml": params_file(Ixx1="10.415", Iyy1="43.569", Izz1="33.179", Ixz1="3.777")},
    ),
    Case(
        "inertia 1e3 kg m^2 on a 0.187 kg link",
        ("params", "--params", "p.toml"),
        {"p.toml": params_file(Ixx1="1e3")},
    ),
    Case(
        "an integer beyond the float range",
        ("params", "--params", "p.toml"),
        {"p.toml": params_file(M2="1" + "0" * 400)},
    ),
    # ---- catalogues: physically meaningful ranges (rdip.feedforward.catalogue) ----
    Case(
        "T = 1e300",
        ("transitions", "--catalogue", "c.toml"),
        {"c.toml": catalogue_file("T = 2.921", "T = 1e300")},
    ),
    Case(
        "T = nan",
        ("transitions", "--catalogue", "c.toml"),
        {"c.toml": catalogue_file("T = 2.921", "T = nan")},
    ),
    Case(
        "end_turns of 1e18",
        ("transitions", "--catalogue", "c.toml"),
        {
            "c.toml": catalogue_file(
                "end_turns = [0, 1, 0]", "end_turns = [0, 1000000000000000000, 0]"
            )
        },
    ),
    Case(
        "u_max = 1e300",
        ("transitions", "--catalogue", "c.toml"),
        {"c.toml": catalogue_file("u_max = 60.0", "u_max = 1e300")},
    ),
    Case(
        "theta_max = -1",
        ("transitions", "--catalogue", "c.toml"),
        {"c.toml": catalogue_file("T = 2.921\ntheta_max = 1.5", "T = 2.921\ntheta_max = -1")},
    ),
    # ---- options, checked when the command line is parsed (rdip.cli.common) ----
    Case("--sample-rate nan", ("solve", "--all", "--sample-rate", "nan")),
    Case("--tol nan (once: after a long solve)", ("solve", "--all", "--tol", "nan")),
    Case("--starts -1 (once: accepted)", ("solve", "--all", "--starts", "-1")),
    Case("--transition 0", ("solve", "--transition", "0")),
    Case("--N with a 1", ("mesh-study", "--N", "1,50")),
    Case("--workers -3", ("run", "--out", "run", "--workers", "-3")),
    Case("--seed -1", ("run", "--out", "run", "--seed", "-1")),
    Case("--trials 0", ("montecarlo", "--trials", "0")),
    Case("--perturb nan", ("montecarlo", "--perturb", "5", "nan")),
    Case("--perturb 100", ("montecarlo", "--perturb", "100")),
    Case("excite --duration -5", ("excite", "sine", "--duration", "-5", "--out", "x.csv")),
    Case("excite --amplitude nan", ("excite", "sine", "--amplitude", "nan", "--out", "x.csv")),
    Case("excite --freq 0", ("excite", "sine", "--freq", "0", "--out", "x.csv")),
    Case("excite --f1 1000 (Hz)", ("excite", "chirp", "--f1", "1000", "--out", "x.csv")),
    Case("excite --ramp 0", ("excite", "sine", "--ramp", "0", "--out", "x.csv")),
    Case("excite --settle -1", ("excite", "sine", "--settle", "-1", "--out", "x.csv")),
    Case("excite --theta-max inf", ("excite", "sine", "--theta-max", "inf", "--out", "x.csv")),
    Case(
        "excite --ramp longer than half --duration",
        ("excite", "sine", "--duration", "4", "--ramp", "3", "--out", "x.csv"),
    ),
    Case(
        "record --alpha0 nan (once: NaN rows)",
        ("record", "cmd.csv", "--pendulum", "1", "--alpha0", "nan", "--out", "r.csv"),
        {"cmd.csv": commands()},
    ),
    Case(
        "record --beta0 10",
        ("record", "cmd.csv", "--pendulum", "2", "--beta0", "10", "--out", "r.csv"),
        {"cmd.csv": commands()},
    ),
    Case(
        "record --noise -1",
        ("record", "cmd.csv", "--pendulum", "1", "--noise", "-1", "--out", "r.csv"),
        {"cmd.csv": commands()},
    ),
    Case(
        "record, a command of 1e300 rad/s^2",
        ("record", "cmd.csv", "--pendulum", "1", "--out", "r.csv"),
        {"cmd.csv": commands(1e300)},
    ),
    Case(
        "identify --com 1e300",
        (
            "identify",
            "rec.csv",
            "--pendulum",
            "1",
            "--mass",
            "0.187",
            "--com",
            "1e300",
            "--out",
            "rig.toml",
        ),
        {"rec.csv": GOOD},
    ),
    Case(
        "identify --mass nan",
        (
            "identify",
            "rec.csv",
            "--pendulum",
            "1",
            "--mass",
            "nan",
            "--com",
            "0.072",
            "--out",
            "rig.toml",
        ),
        {"rec.csv": GOOD},
    ),
    Case("animate --fps 0", ("animate", "--run", "run", "--out", "a.gif", "--fps", "0")),
    Case(
        "animate --width 100000", ("animate", "--run", "run", "--out", "a.gif", "--width", "100000")
    ),
    # ---- recordings (rdip.identify.recording) ----
    Case(
        "recording without a header line",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": recording(header=False)},
    ),
    Case(
        "recording with no motion (once: a triangle-inequality message)",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": recording(alpha_amp=0.0)},
    ),
    Case(
        "UTF-8 BOM (accepted) on a recording with no motion",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": b"\xef\xbb\xbf" + recording(alpha_amp=0.0).encode()},
    ),
    Case(
        "semicolons and decimal commas",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": recording(sep=";", decimal=",")},
    ),
    Case("tab-separated", ("identify", "rec.csv", *IDENTIFY), {"rec.csv": recording(sep="\t")}),
    Case("empty recording", ("identify", "rec.csv", *IDENTIFY), {"rec.csv": ""}),
    Case("a single row", ("identify", "rec.csv", *IDENTIFY), {"rec.csv": recording(n=1)}),
    Case(
        "time going backwards",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": edit_line(GOOD, 101, lambda ln: "0.050" + ln[5:])},
    ),
    Case(
        "a NaN cell",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": edit_line(GOOD, 41, lambda ln: ln.rsplit(",", 1)[0] + ",nan")},
    ),
    Case(
        "an empty cell",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": edit_line(GOOD, 41, lambda ln: ln.rsplit(",", 1)[0] + ",")},
    ),
    Case(
        "a column twice",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": edit_line(GOOD, 1, lambda ln: ln + ",alpha")},
    ),
    Case(
        "angles in degrees",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": edit_line(GOOD, 2, lambda ln: "0.000,0,-180")},
    ),
    # ---- work beyond any meaning, refused at parse time (rdip.cli.common) ----
    Case("--trials 99999999999", ("montecarlo", "--trials", "99999999999", "--workers", "1")),
    Case("--workers 100000", ("montecarlo", "--trials", "2", "--workers", "100000")),
    Case("--starts 100000", ("solve", "--all", "--starts", "100000")),
    # ---- design values the Riccati designs cannot take (rdip.design.schema) ----
    Case(
        "design: hold q = 1e308",
        ("run", "--design", "d.toml", "--out", "o"),
        {"d.toml": design_file("[hold]\nq = [1e308, 300.0, 500.0, 1.0, 10.0, 40.0, 10.0]")},
    ),
    Case(
        "design: hold r = 1e-300",
        ("run", "--design", "d.toml", "--out", "o"),
        {"d.toml": design_file("[hold]\nr = 1e-300")},
    ),
    Case(
        "design: rate_noise 1e300",
        ("run", "--design", "d.toml", "--out", "o"),
        {"d.toml": design_file("[estimator]\nrate_noise = [1e300, 0.03, 0.03]")},
    ),
    Case("design: empty file", ("run", "--design", "d.toml", "--out", "o"), {"d.toml": ""}),
    Case(
        "design: a key given twice",
        ("run", "--design", "d.toml", "--out", "o"),
        {"d.toml": design_file("[hold]\nr = 1.0\nr = 2.0")},
    ),
    Case("--set beyond its range", ("run", "--set", "hold.r=1e-300", "--out", "o")),
    Case("--set of no field", ("run", "--set", "controller.latency=0", "--out", "o")),
    # ---- endless inputs, devices and pipes (rdip.core.fileio.read_input) ----
    Case("--params /dev/zero", ("equilibria", "--params", "/dev/zero")),
    Case("--catalogue /dev/zero", ("transitions", "--catalogue", "/dev/zero")),
    Case("identify /dev/zero", ("identify", "/dev/zero", *IDENTIFY)),
    Case("--params a FIFO", ("equilibria", "--params", "pipe.toml"), fifos=("pipe.toml",)),
    Case("--design a folder", ("run", "--design", "d.toml", "--out", "o"), folders=("d.toml",)),
    # ---- outputs: paths that are not what they name, rdip's own caches (rdip.core.guards) ----
    Case("--out ''", ("solve", "--transition", "11", "--out", "")),
    Case("--write-template ''", ("params", "--write-template", "")),
    Case(
        "--force --out x/..",
        ("solve", "--transition", "11", "--out", "x/..", "--force"),
        folders=("x",),
    ),
    Case(
        "--out linkparent/../newdir",
        ("solve", "--transition", "11", "--out", "lp/../newdir"),
        links={"lp": "/tmp"},
    ),
    Case(
        "--out the compiled-code cache",
        ("solve", "--transition", "11", "--out", "xdg/rdip/native", "--force"),
        folders=("xdg/rdip/native",),
        env={"XDG_CACHE_HOME": "xdg"},
    ),
    Case(
        "--out the default solve cache (RDIP_CACHE elsewhere)",
        ("solve", "--transition", "11", "--out", "xdg/rdip/trajectories", "--force"),
        folders=("xdg/rdip/trajectories",),
        env={"XDG_CACHE_HOME": "xdg"},
    ),
    # ---- the link (rdip.link.transport), checked before any work ----
    Case("hil --port garbage", ("hil", "--port", "garbage!@#", "--out", "o")),
    Case("hil --port /dev/null", ("hil", "--port", "/dev/null", "--out", "o")),
    Case(
        "hil --port a regular file", ("hil", "--port", "port.txt", "--out", "o"), {"port.txt": "x"}
    ),
    # ---- wording ----
    Case(
        "a run folder that is a file",
        ("animate", "--run", "run.txt", "--out", "a.gif"),
        {"run.txt": "x"},
    ),
    Case(
        "a misspelt recording column",
        ("identify", "rec.csv", *IDENTIFY),
        {"rec.csv": with_column(GOOD, "bta")},
    ),
)

COMMAND = "import sys; from rdip.cli import main; sys.argv[0] = 'rdip'; sys.exit(main())"


@dataclass(frozen=True)
class Outcome:
    case: Case
    returncode: int
    stdout: str
    stderr: str


def run_case(case: Case, folder: Path, timeout: float = 120.0) -> Outcome:
    """`rdip ARGS` in `folder` (its own subfolder per case), with a private solve cache."""
    folder.mkdir(parents=True)
    case.lay_out(folder)
    env = {**os.environ, "RDIP_CACHE": str(folder / "cache"), "MPLBACKEND": "Agg", **case.env}
    proc = subprocess.run(
        [sys.executable, "-c", COMMAND, *case.args],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    return Outcome(case, proc.returncode, proc.stdout, in_folder(proc.stderr, folder))


def in_folder(text: str, folder: Path) -> str:
    """`text` with the paths in the case's (temporary) folder as typed there."""
    return text.replace(f"{folder.resolve()}/", "")


def run_all(cases: tuple[Case, ...] = CASES, workers: int | None = None) -> list[Outcome]:
    with tempfile.TemporaryDirectory(prefix="rdip-bad-inputs-") as d:
        root = Path(d)
        with ThreadPoolExecutor(workers or os.cpu_count() or 2) as pool:
            return list(
                pool.map(lambda ic: run_case(ic[1], root / f"case{ic[0]:02d}"), enumerate(cases))
            )


def _cell(text: str) -> str:
    return text.strip().replace("|", "\\|").replace("\n", "<br>")


def markdown(outcomes: list[Outcome]) -> str:
    rows = [
        "| case | command | exit code | what rdip said |",
        "|---|---|---|---|",
    ]
    for o in outcomes:
        command = "rdip " + " ".join(a if a and " " not in a else repr(a) for a in o.case.args)
        rows.append(
            f"| {_cell(o.case.case)} | `{_cell(command)}` | {o.returncode} | {_cell(o.stderr)} |"
        )
    return "\n".join(rows)


def main() -> int:
    outcomes = run_all()
    print("## Bad inputs: what rdip says")
    print()
    print(
        f"Each of these {len(outcomes)} inputs is refused before any work starts, with exit code 2 "
        "and one line naming the file, field or option and what is accepted (file names are "
        "relative to the folder the case ran in). Regenerate the table with "
        "`.venv/bin/python scripts/bad_inputs.py`; "
        "tests/test_bad_inputs.py replays every case."
    )
    print()
    print(markdown(outcomes))
    bad = [o for o in outcomes if o.returncode != 2]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
