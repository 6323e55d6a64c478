"""Property-based fuzzing (Hypothesis) of the files a user hands to rdip: parameter files,
catalogues, recordings and command files, through the loaders and through the command line.

The property everywhere: no traceback, ever. A file is either accepted, and then what was read
is what the range checks promise (finite, within the documented ranges, a model that linearises),
or refused with one line that names the file and, for a field, the field. Examples are
derandomised (the same ones every run) and nothing is stored outside the test's temporary folder.
"""

from __future__ import annotations

import io
import math
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, find, given, settings
from hypothesis import strategies as st

from rdip.cli.main import main
from rdip.core.errors import CatalogueError, ParamsError, RdipError
from rdip.core.params import Params
from rdip.feedforward import catalogue as catalogue_module
from rdip.feedforward.catalogue import load_catalogue
from rdip.identify.experiments import read_commands
from rdip.identify.recording import MAX_ANGLE, RecordingError, read_recording
from toml_text import toml_key, toml_value

FUZZ = settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
SCHEMA_KEYS = (
    *catalogue_module._REQUIRED,
    *catalogue_module._OPTIONAL,
    "schema",
    "name",
    "[[transition]]",
)


# ---- helpers ------------------------------------------------------------------------------------


def write(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_bytes(content.encode("utf-8", "surrogatepass"))
    return path


def cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            rc = main(list(argv))
        except SystemExit as e:  # a parse error
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


def assert_one_line_naming(msg: str, path: Path) -> None:
    assert "\n" not in msg.strip(), msg
    assert "Traceback" not in msg, msg
    assert str(path) in msg, (str(path), msg)


def assert_cli_outcome(rc: int, err: str, path: Path) -> None:
    """Success, or exit code 2 with exactly one line `rdip: error: ...` naming the file."""
    if rc == 0:
        return
    assert rc == 2, (rc, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("rdip: error: "), err
    assert_one_line_naming(lines[0], path)


# Values a user (or a broken tool) may write for a number.
WEIRD = st.one_of(
    st.sampled_from([0.0, -0.0, 1e300, -1e300, 1e-300, 5e-324, 1e6, -1.0, 1e-9, 1e18]),
    st.sampled_from([10**400, -(10**400), 2**63 - 1]),  # TOML integers: no size limit in tomllib
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.text(max_size=8),
    st.booleans(),
    st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=3),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(-9, 9), max_size=2),
)


def scaled(default: float) -> st.SearchStrategy[float]:
    """The default times a factor 10^[-12, 12], either sign (plausible to absurd magnitudes),
    or within a factor 2 of it (mostly accepted)."""
    near = st.floats(0.5, 2.0).map(lambda f: default * f)
    far = st.tuples(st.floats(-12, 12), st.booleans()).map(
        lambda e: (default or 1e-3) * 10 ** e[0] * (-1 if e[1] else 1)
    )
    return st.one_of(near, far)


# ---- parameter files ----------------------------------------------------------------------------

DEFAULTS = Params().as_dict()


@st.composite
def params_documents(draw) -> tuple[str, set[str]]:
    """A parameter file's text and the field names it changed, dropped or added: one to three
    values changed, and now and then a key dropped or an unknown one added (each of those is
    refused before any value is looked at, so they are kept rare)."""
    values: dict[str, Any] = dict(DEFAULTS)
    touched: set[str] = set()
    for name in draw(
        st.lists(st.sampled_from(Params.names()), min_size=1, max_size=3, unique=True)
    ):
        values[name] = draw(st.one_of(scaled(DEFAULTS[name]), WEIRD))
        touched.add(name)
    if draw(st.integers(0, 9)) == 0:
        name = draw(st.sampled_from(Params.names()))
        values.pop(name)
        touched.add(name)
    if draw(st.integers(0, 9)) == 0:
        key = draw(st.text(min_size=1, max_size=6))
        values[key] = draw(WEIRD)
        touched.add(key)
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in values.items()]
    if draw(st.booleans()):
        lines += ["[provenance]", f"note = {toml_value(draw(st.text(max_size=10)))}"]
    return "\n".join(lines) + "\n", touched


def check_params_outcome(path: Path, touched: set[str]) -> None:
    try:
        p = Params.from_toml(path)
    except ParamsError as e:
        msg = str(e)
        assert_one_line_naming(msg, path)
        names = ("not valid TOML", "UTF-8", "unknown key", "is empty", *Params.names(), *touched)
        assert any(n in msg for n in names), msg
        event("refused")
        return
    event("accepted")
    # Accepted: every field within the range its metadata states, and the model linearises.
    from rdip.core.equilibria import analyse_equilibrium, equilibria

    for name, r in Params.ranges().items():
        v = getattr(p, name)
        lo, hi = p.accepted(name)
        assert math.isfinite(v) and r.lo <= lo <= v <= hi <= r.hi, (name, v)
    for ep in equilibria():
        assert np.all(np.isfinite(analyse_equilibrium(ep, p).eigenvalues))


@FUZZ
@given(params_documents())
@example(("l1 = 1e300\n", {"l1"}))  # the cases, on top of a file missing the rest
@example(("".join(f"{k} = {v!r}\n" for k, v in {**DEFAULTS, "c1": 1e300}.items()), {"c1"}))
@example(("".join(f"{k} = {v!r}\n" for k, v in {**DEFAULTS, "g": 1e-300}.items()), {"g"}))
def test_parameter_files_load_or_name_the_field(doc):
    text, touched = doc
    with tempfile.TemporaryDirectory() as d:
        check_params_outcome(write(Path(d), "rig.toml", text), touched)


@FUZZ
@given(
    st.dictionaries(
        st.sampled_from(Params.names()),
        st.one_of(st.floats(0.7, 1.4), st.floats(-12, 12).map(lambda e: 10**e)),  # a factor
        min_size=1,
    )
)
def test_any_magnitude_of_plausible_signs_is_checked_before_the_model(factors):
    """Fields scaled by any power of ten: refused with a ParamsError, or a model whose
    linearisation is finite (never a LinAlgError from an accepted parameter set)."""
    values = {n: DEFAULTS[n] * factors.get(n, 1.0) for n in Params.names()}
    try:
        p = Params(**values)
    except ParamsError as e:
        assert "\n" not in str(e) and any(n in str(e) for n in Params.names())
        event("refused")
        return
    event("accepted")
    from rdip.core.equilibria import analyse_equilibrium, equilibria

    for ep in equilibria():
        assert np.all(np.isfinite(analyse_equilibrium(ep, p).eigenvalues))


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: min(max(10**e, lo), hi))


@st.composite
def plausible_rigs(draw) -> dict[str, float]:
    """Parameter sets anywhere in the documented ranges: masses, lengths and g log-uniform,
    each pendulum a solid box (half-sizes 0.2 mm .. 4 m) turned about body y, friction from
    1e-6 to 100 times critical."""
    v: dict[str, float] = {}
    for n in ("l1", "l2", "L1", "R1", "r1"):
        v[n] = draw(log_uniform(1e-3, 5.0))
    v["r2"] = draw(st.floats(-5.0, 5.0))
    v["g"] = draw(st.floats(1.0, 30.0))
    for k in ("1", "2"):
        m = v["M" + k] = draw(log_uniform(1e-3, 50.0))
        a, b, c = (draw(log_uniform(2e-4, 4.0)) for _ in range(3))
        principal = np.array([b * b + c * c, a * a + c * c, a * a + b * b]) * m / 3
        phi = draw(st.floats(0.0, math.pi))
        R = np.array(
            [[math.cos(phi), 0, math.sin(phi)], [0, 1, 0], [-math.sin(phi), 0, math.cos(phi)]]
        )
        tensor = R @ np.diag(principal) @ R.T
        v["Ixx" + k], v["Iyy" + k], v["Izz" + k] = tensor[0, 0], tensor[1, 1], tensor[2, 2]
        v["Ixz" + k] = tensor[0, 2]
    for k in ("1", "2"):
        m, l, ixx = v["M" + k], v["l" + k], v["Ixx" + k]
        crit = 2 * math.sqrt((ixx + m * l * l) * m * v["g"] * l)
        v["c" + k] = draw(log_uniform(1e-6, 99.0)) * crit
    return v


@FUZZ
@given(plausible_rigs())
def test_every_plausible_rig_is_accepted_and_linearises(values):
    """Anywhere inside the ranges (docs/reference/model.md#parameters) is a model: accepted, and its
    linearisation at every equilibrium finite (no LinAlgError, no overflow)."""
    from rdip.core.equilibria import analyse_equilibrium, equilibria

    p = Params(**values)  # box half-sizes keep sqrt(I/M) within [0.16 mm, 3.3 m]
    for ep in equilibria():
        an = analyse_equilibrium(ep, p)
        assert np.all(np.isfinite(an.eigenvalues))


@FUZZ
@given(st.one_of(st.text(max_size=200), st.binary(max_size=200)))
def test_broken_parameter_files(content):
    with tempfile.TemporaryDirectory() as d:
        check_params_outcome(write(Path(d), "junk.toml", content), set())


@FUZZ
@given(params_documents())
def test_rdip_params_never_tracebacks(doc):
    text, _ = doc
    with tempfile.TemporaryDirectory() as d:
        path = write(Path(d), "rig.toml", text)
        rc, out, err = cli("params", "--params", str(path))
        assert_cli_outcome(rc, err, path)
        if rc == 0:
            assert Params.from_toml(path).content_hash() in out


# ---- catalogues ---------------------------------------------------------------------------------


def base_transitions() -> list[dict[str, Any]]:
    """A valid tour EP0 -> EP3 -> EP1 -> EP0 with every optional key used once."""
    common = {"T": 2.5, "theta_max": 1.5, "theta_dot_max": 7.0, "u_max": 50.0}
    return [
        {"number": 1, "start": "EP0", "end": "EP3", **common, "end_turns": [0, 1, 0]},
        {
            "number": 2,
            "start": "EP3",
            "end": "EP1",
            **common,
            "start_turns": [0, 1, 0],
            "alpha_bounds": [-4.0, 7.0],
            "beta_bounds": [-4.0, 4.0],
        },
        {"number": 3, "start": "EP1", "end": "EP0", **common, "alpha_dot_max": 30.0},
    ]


CATALOGUE_VALUES = st.one_of(
    WEIRD,
    st.sampled_from(["EP0", "EP1", "EP2", "EP3", "ep2", "EP9", ""]),
    st.lists(  # turns
        st.one_of(st.integers(-12, 12), st.sampled_from([10**18, -(10**18), 2**63 - 1])),
        min_size=3,
        max_size=3,
    ),
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2),  # bounds
    st.floats(1e-3, 100.0),
)


@st.composite
def catalogue_documents(draw) -> str:
    top: dict[str, Any] = {"schema": 1, "name": "fuzz"}
    if draw(st.integers(0, 9)) == 0:
        top[draw(st.sampled_from(["schema", "name", "extra"]))] = draw(WEIRD)
    trs = base_transitions()
    keys = (*catalogue_module._REQUIRED, *catalogue_module._OPTIONAL)
    for _ in range(draw(st.integers(1, 2))):
        tr = trs[draw(st.integers(0, len(trs) - 1))]
        key = draw(st.sampled_from(keys))
        if draw(st.integers(0, 9)) == 0:
            tr.pop(key, None)
        else:
            tr[key] = draw(CATALOGUE_VALUES)
    if draw(st.integers(0, 9)) == 0:
        trs[0]["bogus"] = 1
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in top.items()]
    for tr in trs:
        lines += ["", "[[transition]]"] + [
            f"{toml_key(k)} = {toml_value(v)}" for k, v in tr.items()
        ]
    return "\n".join(lines) + "\n"


def check_catalogue_outcome(path: Path) -> None:
    try:
        cat = load_catalogue(path)
    except CatalogueError as e:
        msg = str(e)
        assert_one_line_naming(msg, path)
        assert any(
            k in msg for k in (*SCHEMA_KEYS, "not valid TOML", "UTF-8", "unknown", "is empty")
        ), msg
        event("refused")
        return
    event("accepted")
    c = catalogue_module
    for tr in cat:
        assert 0 < tr.T <= c.T_MAX and 1 <= tr.number <= c.MAX_NUMBER
        assert np.all(np.isfinite(tr.x0)) and np.all(np.isfinite(tr.xT))
        lim = tr.limits
        assert 0 < lim.theta_max <= c.THETA_MAX and 0 < lim.theta_dot_max <= c.RATE_MAX
        assert 0 < lim.u_max <= c.U_MAX
        for b in (lim.alpha_bounds, lim.beta_bounds):
            assert b is None or -c.ANGLE_BOUND <= b[0] < b[1] <= c.ANGLE_BOUND


@FUZZ
@given(catalogue_documents())
def test_catalogue_files_load_or_name_transition_and_field(text):
    with tempfile.TemporaryDirectory() as d:
        check_catalogue_outcome(write(Path(d), "cat.toml", text))


ANY_INT = st.one_of(
    st.integers(-12, 12), st.integers(), st.sampled_from([10**18, -(10**18), 2**63 - 1, 10**400])
)
ANY_FLOAT = st.one_of(st.floats(), st.floats(1e-6, 1e6), ANY_INT)


@FUZZ
@given(
    st.integers(0, 2),
    st.one_of(
        st.tuples(
            st.sampled_from(["T", "theta_max", "theta_dot_max", "u_max", "alpha_dot_max"]),
            ANY_FLOAT,
        ),
        st.tuples(
            st.sampled_from(["start_turns", "end_turns"]),
            st.lists(ANY_INT, min_size=3, max_size=3),
        ),
        st.tuples(
            st.sampled_from(["alpha_bounds", "beta_bounds"]),
            st.lists(ANY_FLOAT, min_size=2, max_size=2).map(sorted),
        ),
    ),
)
@example(2, ("T", 1e300))  # the cases
@example(0, ("end_turns", [0, 10**18, 0]))
@example(0, ("u_max", 1e300))
def test_catalogue_numbers_of_any_magnitude(which, change):
    """One number of one transition set to anything of the right type: loaded within the
    documented ranges, or refused naming that transition and key."""
    key, value = change
    trs = base_transitions()
    trs[which][key] = value
    lines = ["schema = 1"]
    for tr in trs:
        lines += ["", "[[transition]]"] + [f"{k} = {toml_value(v)}" for k, v in tr.items()]
    with tempfile.TemporaryDirectory() as d:
        path = write(Path(d), "cat.toml", "\n".join(lines) + "\n")
        try:
            check_catalogue_outcome(path)
            load_catalogue(path)
        except CatalogueError as e:
            assert f"transition {which + 1}" in str(e), str(e)
            words = (key, key.split("_")[0], "theta_max")  # bounds/turns errors may name theta
            assert any(w in str(e) for w in words), str(e)


@FUZZ
@given(st.one_of(st.text(max_size=200), st.binary(max_size=200)))
def test_broken_catalogue_files(content):
    with tempfile.TemporaryDirectory() as d:
        check_catalogue_outcome(write(Path(d), "junk.toml", content))


@FUZZ
@given(catalogue_documents())
def test_rdip_transitions_never_tracebacks(text):
    with tempfile.TemporaryDirectory() as d:
        path = write(Path(d), "cat.toml", text)
        rc, out, err = cli("transitions", "--catalogue", str(path))
        assert_cli_outcome(rc, err, path)
        if rc == 0:
            assert f"({path})" in out


# ---- recordings and command files ---------------------------------------------------------------

CELL_JUNK = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "", " ", "abc", "1e400", "0,5", "1e300", "NaN"]),
    st.text(max_size=5),
    st.floats().map(repr),
)


@st.composite
def recording_documents(draw) -> str | bytes:
    """A recording's CSV text: mostly well formed, with 0-3 of the things files from other
    tools do wrong (separators, decimal commas, BOM, no header, junk cells, gaps...)."""
    # sampled_from draws its first elements most often: the well-formed choice comes first.
    n = draw(st.sampled_from([150, 150, 150, 100, 99, 2, 1, 0]))
    dt = draw(st.sampled_from([1e-3, 1e-3, 1e-3, 2e-3, 1e-2, 0.02, 1.0, 1e-7]))
    amp = draw(st.sampled_from([0.3, 0.3, 0.3, 0.3, 1e-5, 0.0, 10.0, 4000.0]))
    names = ["t", "theta", "alpha", "beta"][: draw(st.sampled_from([4, 4, 4, 3, 2]))]
    if draw(st.booleans()):
        names = draw(st.permutations(names))
    t = np.arange(n) * dt
    cols = {
        "t": t,
        "theta": 0.01 * np.sin(2 * t),
        "alpha": -math.pi + amp * np.cos(8 * t),
        "beta": 0.05 * np.sin(9 * t),
    }
    rows = [[f"{cols[c][k]:.9g}" for c in names] for k in range(n)]
    header = list(names)
    sep, bom, comment = ",", False, draw(st.booleans())
    n_faults = draw(st.sampled_from([0, 0, 0, 1, 1, 2, 3]))  # 0 first: often none
    for fault in draw(st.lists(st.integers(0, 11), min_size=n_faults, max_size=n_faults)):
        if fault == 0:
            sep = draw(st.sampled_from([";", "\t", " "]))
        elif fault == 1:
            rows = [[c.replace(".", ",") for c in r] for r in rows]
        elif fault == 2:
            bom = True
        elif fault == 3:
            header = []
        elif fault == 4 and rows:
            r = draw(st.integers(0, len(rows) - 1))
            if rows[r]:
                rows[r][draw(st.integers(0, len(rows[r]) - 1))] = draw(CELL_JUNK)
        elif fault == 5 and len(rows) > 2:
            r = draw(st.integers(1, len(rows) - 1))
            rows[r - 1], rows[r] = rows[r], rows[r - 1]
        elif fault == 6 and rows:
            del rows[draw(st.integers(0, len(rows) - 1))][-1]
        elif fault == 7:
            header = [*header, draw(st.sampled_from(header or ["t"]))]
            rows = [[*r, r[0]] if r else r for r in rows]
        elif fault == 8 and len(rows) > 10:
            del rows[5:8]  # a gap
        elif fault == 9:
            header = [draw(st.text(max_size=6)) for _ in names]
        elif fault == 10:
            rows.insert(draw(st.integers(0, len(rows))), [draw(st.text(max_size=12))])
        elif fault == 11:
            return draw(st.one_of(st.text(max_size=300), st.binary(max_size=300)))
    lines = (["# recorded by a fuzzer"] if comment else []) + ([sep.join(header)] if header else [])
    lines += [sep.join(r) for r in rows]
    text = "\n".join(lines) + "\n"
    return ("\ufeff" + text) if bom else text


def check_recording_outcome(path: Path, cpr) -> None:
    try:
        rec = read_recording(path, cpr)
    except RecordingError as e:
        assert_one_line_naming(str(e), path)
        event("refused")
        return
    event("accepted")
    dt = np.diff(rec.t)
    assert rec.t[0] == 0 and np.all(dt > 0) and rec.t.size >= 100
    for name in ("theta", "alpha", "beta"):
        v = getattr(rec, name)
        assert v is None or (np.all(np.isfinite(v)) and np.abs(v).max() <= MAX_ANGLE)


@FUZZ
@given(recording_documents(), st.sampled_from([None, (20000, 8192, 4096)]))
def test_recordings_read_or_name_the_file(content, cpr):
    with tempfile.TemporaryDirectory() as d:
        check_recording_outcome(write(Path(d), "rec.csv", content), cpr)


@FUZZ
@given(recording_documents())
def test_command_files_read_or_name_the_file(content):
    # The same generator with the columns renamed t,u (the first two are t and another).
    if isinstance(content, str):
        content = content.replace("theta", "u").replace("alpha", "u2").replace("beta", "u3")
    with tempfile.TemporaryDirectory() as d:
        path = write(Path(d), "cmd.csv", content)
        try:
            t, u = read_commands(path)
        except RecordingError as e:
            assert_one_line_naming(str(e), path)
            return
        assert t[0] == 0 and np.all(np.diff(t) > 0) and np.all(np.isfinite(u))


class _StopBeforeTheFit(Exception):
    pass


@FUZZ
@given(recording_documents(), st.sampled_from(["1", "2"]))
def test_rdip_identify_never_tracebacks(content, pendulum):
    """Through the command line up to the fit (the fit itself is stopped: it is the
    identification tests' subject, and long)."""
    with tempfile.TemporaryDirectory() as d:
        path = write(Path(d), "rec.csv", content)
        argv = ["identify", str(path), "--pendulum", pendulum, "--mass", "0.15", "--com", "0.1"]
        with mock.patch("rdip.identify.estimate.identify", side_effect=_StopBeforeTheFit):
            try:
                rc, _, err = cli(*argv, "--out", str(Path(d) / "rig.toml"))
            except _StopBeforeTheFit:
                event("reached the fit")
                return  # the recording passed every check: the fit would start here
        assert_cli_outcome(rc, err, path)
        assert rc == 2


def _reads(content, reader) -> bool:
    with tempfile.TemporaryDirectory() as d:
        try:
            reader(write(Path(d), "f", content))
        except RdipError:
            return False
    return True


@pytest.mark.parametrize(
    ("strategy", "reader"),
    [
        (params_documents().map(lambda doc: doc[0]), Params.from_toml),
        (catalogue_documents(), load_catalogue),
        (recording_documents(), read_recording),
    ],
    ids=["params", "catalogue", "recording"],
)
def test_the_generators_make_accepted_and_refused_files(strategy, reader):
    """Not vacuous: each generator draws files the loader accepts and files it refuses."""
    once = settings(max_examples=300, database=None, derandomize=True)
    find(strategy, lambda c: _reads(c, reader), settings=once)
    find(strategy, lambda c: not _reads(c, reader), settings=once)


@pytest.mark.parametrize("command", ["params", "transitions"])
def test_a_folder_given_as_file_is_one_line(tmp_path, command):
    flag = "--params" if command == "params" else "--catalogue"
    rc, _, err = cli(command, flag, str(tmp_path))
    assert_cli_outcome(rc, err, tmp_path)
    assert rc == 2


def test_errors_are_rdip_errors():
    assert issubclass(RecordingError, RdipError) and issubclass(CatalogueError, RdipError)
