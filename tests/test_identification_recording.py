"""Recording files (format, validation, counts) and the excitation command sequences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdip.core.hardware import ENCODER_CPR, SAMPLE_PERIOD
from rdip.core.params import Params
from rdip.identify.experiments import (
    ArmLimits,
    chirp,
    free_decay,
    read_commands,
    sine,
    write_commands,
)
from rdip.identify.recording import (
    Recording,
    RecordingError,
    arm_motion_from_theta,
    read_recording,
    write_recording,
)
from rdip.rig.plant import PlantProfile
from rdip.rig.simulated import SimulatedRig


def _write(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def _good_rows(n=200, dt=1e-3):
    t = np.arange(n) * dt
    return [(f"{tk:.4f}", 0.0, -math.pi + 0.1 * math.cos(8 * tk), 0.05) for tk in t]


def test_round_trip_and_optional_beta(tmp_path):
    t = np.arange(300) * SAMPLE_PERIOD
    rec = Recording(t, 0.01 * t, -np.pi + 0.2 * np.cos(8 * t), None, "x")
    write_recording(tmp_path / "r.csv", rec, comment="synthetic\nsecond line")
    back = read_recording(tmp_path / "r.csv")
    assert back.beta is None
    np.testing.assert_allclose(back.alpha, rec.alpha, atol=1e-9)
    rows = _good_rows()
    p = _write(
        tmp_path / "reordered.csv",
        "alpha,beta,t,theta,u_extra",
        [(r[2], r[3], r[0], r[1], 9) for r in rows],
    )
    rec2 = read_recording(p)
    assert rec2.beta is not None and rec2.t[1] == pytest.approx(1e-3)


def test_counts_with_cpr(tmp_path):
    t = np.arange(200) * SAMPLE_PERIOD
    counts = np.column_stack([t * 0, np.round(-4096 + 100 * np.cos(8 * t)), t * 0 + 7])
    rows = [(f"{a:.3f}", int(b), int(c), int(d)) for a, (b, c, d) in zip(t, counts, strict=True)]
    p = _write(tmp_path / "c.csv", "t,theta,alpha,beta", rows)
    rec = read_recording(p, cpr=ENCODER_CPR)
    np.testing.assert_allclose(rec.alpha, counts[:, 1] * 2 * np.pi / 8192)
    assert rec.resolution[2] == pytest.approx(2 * np.pi / 4096)
    with pytest.raises(RecordingError, match="look like degrees or encoder counts"):
        read_recording(p)  # counts read as radians


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda h, r: ("t,theta,beta", [x[:2] + x[3:] for x in r]), "missing column 'alpha'"),
        (lambda h, r: ("t,theta,alpha,beta", r[:50]), "only 50 samples"),
        (
            lambda h, r: (h, [*r[:20], (r[19][0], *r[20][1:]), *r[21:]]),
            "line 22: time is not increasing",
        ),
        (lambda h, r: (h, r[:100] + r[130:]), "a gap of 0.031 s"),
        (
            lambda h, r: (h, [*r[:10], (r[10][0], "nan", r[10][2], r[10][3]), *r[11:]]),
            "line 12: theta is nan",
        ),
        (
            lambda h, r: (h, [*r[:10], (r[10][0], "abc", r[10][2], r[10][3]), *r[11:]]),
            "line 12: theta = 'abc'",
        ),
        (lambda h, r: (h, [*r[:10], r[10][:3], *r[11:]]), "line 12: 3 fields"),
        (lambda h, r: (h, [(x[0], x[1], math.degrees(float(x[2])), x[3]) for x in r]), "degrees"),
        (lambda h, r: (h, [(float(x[0]) * 1000, *x[1:]) for x in r]), "milliseconds"),
        (lambda h, r: (h, [(float(x[0]) * 50, *x[1:]) for x in r]), "too coarse"),
        (lambda h, r: ("", r), "no header line"),
    ],
)
def test_bad_files_give_clear_errors(tmp_path, mutate, message):
    header, rows = mutate("t,theta,alpha,beta", _good_rows())
    path = tmp_path / "bad.csv"
    text = (header + "\n" if header else "") + "\n".join(",".join(map(str, r)) for r in rows)
    path.write_text(text + "\n")
    with pytest.raises(RecordingError, match=message):
        read_recording(path)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(RecordingError, match=r"no such (CSV )?file"):
        read_recording(tmp_path / "absent.csv")
    (tmp_path / "b.csv").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(RecordingError, match="not a text"):
        read_recording(tmp_path / "b.csv")
    (tmp_path / "frac.csv").write_text(
        "t,theta,alpha\n" + "\n".join(f"{k / 1000},0,1.5" for k in range(200))
    )
    with pytest.raises(RecordingError, match="not a whole count"):
        read_recording(tmp_path / "frac.csv", cpr=ENCODER_CPR)


def test_savitzky_golay_arm_motion_on_quantised_theta():
    t = np.arange(4001) * SAMPLE_PERIOD
    theta = 0.3 * np.sin(2 * np.pi * t)
    q = 2 * np.pi / 20000
    thd, u = arm_motion_from_theta(t, np.round(theta / q) * q)
    inner = slice(50, -50)
    np.testing.assert_allclose(thd[inner], (0.6 * np.pi * np.cos(2 * np.pi * t))[inner], atol=2e-2)
    u_true = -0.3 * (2 * np.pi) ** 2 * np.sin(2 * np.pi * t)
    assert np.sqrt(np.mean((u - u_true)[inner] ** 2)) < 0.02 * np.abs(u_true).max()


@pytest.mark.parametrize(
    "exc",
    [sine(0.1, 1.5, 6.0, ramp=1.0, settle=2.0), chirp(0.05, 0.3, 3.0, 8.0, settle=1.0)],
    ids=["sine", "chirp"],
)
def test_excitation_starts_and_ends_at_rest_and_rig_follows_it(exc):
    """The arm motion returned is exactly what the rig does under the held commands, the
    excitation is the intended sinusoid, and the arm ends at rest near 0."""
    assert exc.u[0] == pytest.approx(0.0, abs=1e-3) and exc.u[-1] == 0.0
    assert abs(exc.theta[-1]) < 1e-4 and abs(exc.theta_dot[-1]) < 1e-4
    rig = SimulatedRig(
        Params(),
        PlantProfile("ideal"),
        np.array([0, -np.pi, 0, 0, 0, 0, 0.0]),
        np.random.default_rng(0),
    )
    theta = np.empty(exc.t.size)
    for k in range(exc.t.size):
        theta[k] = rig.state[0]
        rig.step(float(exc.u[k]))
    np.testing.assert_allclose(theta, exc.theta, atol=1e-9)
    if exc.kind == "sine":
        mid = (exc.t > 1.5) & (exc.t < 4.5)
        np.testing.assert_allclose(exc.theta[mid], 0.1 * np.sin(3 * np.pi * exc.t[mid]), atol=1e-5)
    exc.check(ArmLimits())


def test_limits_are_enforced_and_reported():
    exc = sine(0.5, 2.0, 5.0)
    use = exc.limit_use(ArmLimits())
    assert use["u"] > 100
    with pytest.raises(RecordingError, match=r"u at \d+ % of its limit"):
        exc.check(ArmLimits())
    with pytest.raises(RecordingError, match="ramp"):
        sine(0.1, 1.0, 1.0, ramp=0.8)


def test_command_file_round_trip(tmp_path):
    exc = chirp(0.05, 0.5, 2.0, 4.0)
    write_commands(tmp_path / "c.csv", exc, ArmLimits())
    t, u = read_commands(tmp_path / "c.csv")
    np.testing.assert_allclose(t, exc.t, atol=1e-9)
    np.testing.assert_allclose(u, exc.u, rtol=1e-9, atol=1e-12)
    assert (tmp_path / "c.csv").read_text().startswith("# rdip excitation: chirp")
    fd = free_decay(2.0)
    assert fd.t.size == 2001 and not fd.u.any()


# ---- files from other tools: each problem named ---------------------------------------------------


def _text(rows, header="t,theta,alpha,beta", sep=","):
    return "\n".join([header, *(sep.join(map(str, r)) for r in rows)]) + "\n"


def _one_line_error(path, *needles, reader=read_recording):
    with pytest.raises(RecordingError) as exc:
        reader(path)
    msg = str(exc.value)
    assert str(path) in msg and "\n" not in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    return msg


def test_utf8_bom_from_a_spreadsheet_is_accepted(tmp_path):
    rows = _good_rows()
    plain = tmp_path / "plain.csv"
    plain.write_text(_text(rows))
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + _text(rows).encode())
    a, b = read_recording(plain), read_recording(bom)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.alpha, b.alpha)


def test_no_header_line_whose_numbers_repeat(tmp_path):
    # The first sample 0,0,-3.1,0 has equal cells: once read as a repeated column name.
    rows = [(0, 0, -3.1, 0), *_good_rows()[1:]]
    path = tmp_path / "nohdr.csv"
    path.write_text(_text(rows)[len("t,theta,alpha,beta\n") :])
    _one_line_error(path, "line 1: no header line", "0,0,-3.1,0", "t,theta,alpha[,beta]")


def test_repeated_column_name_is_named(tmp_path):
    path = tmp_path / "rep.csv"
    path.write_text(_text([(*r, r[2]) for r in _good_rows()], "t,theta,alpha,beta,alpha"))
    _one_line_error(path, "line 1: column 'alpha' appears more than once")


@pytest.mark.parametrize(
    ("sep", "decimal", "needle"),
    [
        (";", ".", "separated by semicolons ("),
        (";", ",", "separated by semicolons and the numbers have decimal commas"),
        ("\t", ".", "separated by tabs"),
        (" ", ".", "separated by spaces"),
    ],
)
def test_spreadsheet_locale_exports(tmp_path, sep, decimal, needle):
    rows = [tuple(str(v).replace(".", decimal) for v in r) for r in _good_rows()]
    path = tmp_path / "eu.csv"
    path.write_text(_text(rows, "t theta alpha beta".replace(" ", sep), sep))
    _one_line_error(path, "line 1:", needle, "comma-separated values with decimal points")


def test_quoted_decimal_comma_cell(tmp_path):
    rows = [(f'"{r[0]}"'.replace(".", ","), *r[1:]) for r in _good_rows()]
    path = tmp_path / "q.csv"
    path.write_text(_text(rows))
    _one_line_error(path, "line 2: t = '0,0000' is not a number", "decimal comma")


@pytest.mark.parametrize(
    ("content", "needles"),
    [
        ("", ("empty: no header and no data",)),
        ("# only a comment\n\n", ("empty: no header and no data",)),
        ("t,theta,alpha,beta\n", ("a header but no data lines",)),
        ("t,theta,alpha\n0,0,-3.1\n", ("only 1 sample", "at least 100")),
        ("t,theta,alpha\n0,0,-3.1\x00\n", ("NUL bytes",)),
    ],
)
def test_empty_and_tiny_files(tmp_path, content, needles):
    path = tmp_path / "small.csv"
    path.write_text(content)
    _one_line_error(path, *needles)


@pytest.mark.parametrize(
    ("cell", "needle"),
    [
        ("nan", "line 42: alpha is nan"),
        ("-inf", "line 42: alpha is -inf"),
        ("", "line 42: alpha is empty"),
    ],
)
def test_non_finite_and_empty_cells(tmp_path, cell, needle):
    rows = _good_rows()
    rows[40] = (rows[40][0], rows[40][1], cell, rows[40][3])
    path = tmp_path / "cells.csv"
    path.write_text(_text(rows))
    _one_line_error(path, needle)


def test_non_monotonic_time_names_the_line(tmp_path):
    rows = _good_rows()
    rows[60], rows[61] = rows[61], rows[60]
    path = tmp_path / "swap.csv"
    path.write_text("# a comment line first\n" + _text(rows))
    _one_line_error(path, "line 64: time is not increasing", "t = 0.06 s after 0.061 s")


def test_time_step_finer_than_any_readout(tmp_path):
    rows = [(f"{k * 1e-7:.10f}", *r[1:]) for k, r in enumerate(_good_rows())]
    path = tmp_path / "fine.csv"
    path.write_text(_text(rows))
    _one_line_error(path, "t must be in seconds")


def test_counts_beyond_two_turns(tmp_path):
    rows = [(r[0], 0, -4096 if k != 7 else 10**12, 0) for k, r in enumerate(_good_rows())]
    path = tmp_path / "counts.csv"
    path.write_text(_text(rows))
    with pytest.raises(
        RecordingError, match=r"line 9: alpha = 1e\+12 counts .* more than two turns"
    ):
        read_recording(path, cpr=ENCODER_CPR)


def test_a_pendulum_that_never_moves_is_refused_before_any_fit(tmp_path):
    from rdip.identify.recording import MIN_MOTION_COUNTS, check_motion

    q = 2 * np.pi / ENCODER_CPR[1]
    t = np.arange(500) * SAMPLE_PERIOD
    still = -np.pi + q * np.round(2 * np.sin(30 * t))  # +-2 counts of quantisation flicker
    rec = Recording(t, 0 * t, still, None, "still.csv")
    with pytest.raises(RecordingError) as exc:
        check_motion(rec, 1)
    assert "still.csv: alpha never moves more than 4 encoder count(s)" in str(exc.value)
    assert "did not swing" in str(exc.value)
    moving = Recording(t, 0 * t, -np.pi + (MIN_MOTION_COUNTS + 1) * q * np.sin(30 * t), None, "m")
    check_motion(moving, 1)
    with pytest.raises(RecordingError, match="no 'beta' column"):
        check_motion(moving, 2)


def test_write_recording_refuses_non_finite_samples(tmp_path):
    t = np.arange(200) * SAMPLE_PERIOD
    alpha = -np.pi + 0.1 * np.cos(8 * t)
    alpha[150] = np.nan
    out = tmp_path / "diverged.csv"
    with pytest.raises(RecordingError, match=r"not written: alpha is nan at t = 0\.15 s"):
        write_recording(out, Recording(t, 0 * t, alpha, None))
    assert not out.exists()


def test_command_file_with_an_impossible_acceleration(tmp_path):
    path = tmp_path / "cmd.csv"
    path.write_text(
        "t,u\n" + "\n".join(f"{k / 1000:.3f},{1e300 if k == 5 else 0}" for k in range(200))
    )
    _one_line_error(path, "line 7: u = 1e+300 rad/s^2 is beyond any arm", reader=read_commands)


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: sine(0.1, 1.0, -5.0), "the duration must be in (0, 3600] s, got -5.0"),
        (lambda: sine(0.1, 1.0, 1e300), "the duration must be in (0, 3600] s"),
        (lambda: free_decay(1e300), "the duration must be in (0, 3600] s"),
        (lambda: sine(math.nan, 1.0, 5.0), "amplitude"),
        (lambda: chirp(0.1, 0.5, 1e3, 5.0), "frequencies must be in (0, 100] Hz"),
        (lambda: sine(0.1, 1.0, 5.0, settle=-1.0), "settle time"),
    ],
)
def test_excitation_settings_are_checked_in_order(make, needle):
    with pytest.raises(RecordingError) as exc:
        make()
    assert needle in str(exc.value)
