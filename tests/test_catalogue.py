"""The transition catalogue: the paper's 12 transitions (docs/reference/model.md#the-transition-catalogue), the Eulerian
circuit, user catalogue files and every validation rule."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import rdip
from rdip import CatalogueError
from rdip.feedforward.catalogue import Catalogue, Limits, load_catalogue
from toml_text import toml_value

PI = np.pi
# The paper's Tables 2-4: number, start, end, x*(0), x*(T) (theta, alpha, beta), T, theta_lim,
# thetadot_lim, u_lim.
SPEC_TRANSITIONS = [
    (1, "EP0", "EP1", (0, -PI, 0), (0, -PI, -PI), 2.000, 1.7, 7.0, 50),
    (2, "EP1", "EP2", (0, -PI, -PI), (0, 0, -PI), 2.500, 1.5, 7.0, 50),
    (3, "EP2", "EP3", (0, 0, -PI), (0, 2 * PI, 0), 2.921, 1.5, 7.0, 60),
    (4, "EP3", "EP2", (0, 0, 0), (0, 0, -PI), 2.000, 1.5, 12, 70),
    (5, "EP2", "EP1", (0, 0, -PI), (0, -PI, -PI), 2.000, 1.5, 7.0, 50),
    (6, "EP1", "EP3", (0, -PI, -PI), (0, 0, 0), 2.500, 1.5, 7.0, 50),
    (7, "EP3", "EP1", (0, 0, 0), (0, -PI, -PI), 2.000, 1.5, 7.0, 70),
    (8, "EP1", "EP0", (0, -PI, -PI), (0, -PI, 0), 1.800, 1.5, 7.0, 50),
    (9, "EP0", "EP2", (0, -PI, 0), (0, 0, -PI), 3.000, 1.5, 7.0, 50),
    (10, "EP2", "EP0", (0, 0, -PI), (0, -PI, 0), 2.500, 1.5, 7.0, 50),
    (11, "EP0", "EP3", (0, -PI, 0), (0, 0, 0), 2.500, 1.5, 7.0, 50),
    (12, "EP3", "EP0", (0, 0, 0), (0, -PI, 0), 2.500, 1.5, 8.0, 50),
]


# ---- writing catalogue files by hand ----------------------------------------------------------


def write_catalogue(
    path: Path, transitions: list[dict[str, Any]], top: dict[str, Any] | None = None
) -> Path:
    top = {"schema": 1, "name": "test catalogue"} if top is None else top
    lines = [f"{k} = {toml_value(v)}" for k, v in top.items()]
    for tr in transitions:
        lines += ["", "[[transition]]"] + [f"{k} = {toml_value(v)}" for k, v in tr.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def entry(number: int = 1, start: str = "EP0", end: str = "EP3", **changes: Any) -> dict:
    e = {
        "number": number,
        "start": start,
        "end": end,
        "T": 2.5,
        "theta_max": 1.5,
        "theta_dot_max": 7.0,
        "u_max": 50.0,
    }
    e.update(changes)
    return e


def triangle() -> list[dict]:
    """A valid three-transition tour EP0 -> EP3 -> EP1 -> EP0."""
    return [
        entry(1, "EP0", "EP3"),
        entry(2, "EP3", "EP1", u_max=70.0),
        entry(3, "EP1", "EP0", T=1.8),
    ]


def catalogue_error(path: Path, *needles: str) -> str:
    with pytest.raises(CatalogueError) as exc:
        load_catalogue(path)
    msg = str(exc.value)
    assert str(path) in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert "\n" not in msg
    return msg


def bad_entry(tmp_path: Path, which: int = 2, /, **changes: Any) -> Path:
    """The triangle with its transition `which` (1-based) changed; keys set to None are
    removed."""
    trs = triangle()
    e = trs[which - 1]
    for k, v in changes.items():
        if v is None:
            e.pop(k)
        else:
            e[k] = v
    return write_catalogue(tmp_path / "cat.toml", trs)


# ---- the built-in catalogue -------------------------------------------------------------------


def test_builtin_has_the_12_transitions_of_spec():
    cat = load_catalogue()
    assert len(cat) == 12
    assert cat.source == "built-in catalogue"
    for tr, row in zip(cat, SPEC_TRANSITIONS, strict=True):
        number, start, end, x0, xT, T, th, thd, u = row
        assert tr.number == number
        assert (tr.start.name, tr.end.name) == (start, end)
        assert tr.x0.shape == (7,) and tr.xT.shape == (7,)
        np.testing.assert_allclose(tr.x0, [*x0, 0, 0, 0, 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(tr.xT, [*xT, 0, 0, 0, 0], rtol=0, atol=1e-15)
        assert tr.T == T
        assert (tr.limits.theta_max, tr.limits.theta_dot_max, tr.limits.u_max) == (th, thd, u)
        assert tr.limits.alpha_bounds is None and tr.limits.beta_bounds is None
        assert tr.label == f"{number}: {start} -> {end}"


def test_transition_3_ends_at_plus_two_pi():
    tr = load_catalogue().get(3)
    assert tr.xT[1] == pytest.approx(2 * PI, abs=1e-15)
    assert tr.end.name == "EP3"
    np.testing.assert_array_equal(tr.end.state, np.zeros(7))  # the EP itself is wrapped
    # No other transition uses unwrapped angles.
    for t in load_catalogue():
        if t.number != 3:
            np.testing.assert_array_equal(t.xT, t.end.state)
        np.testing.assert_array_equal(t.x0, t.start.state)


def test_builtin_is_an_eulerian_circuit():
    cat = load_catalogue()
    assert cat.chain_problems() == []
    assert cat.is_eulerian_circuit()
    edges = {(t.start.index, t.end.index) for t in cat}
    assert edges == {(i, j) for i in range(4) for j in range(4) if i != j}
    assert cat.transitions[0].start.name == cat.transitions[-1].end.name == "EP0"


def test_get_unknown_number():
    cat = load_catalogue()
    assert cat.get(12).end.name == "EP0"
    with pytest.raises(CatalogueError, match="no transition 13"):
        cat.get(13)


def test_as_dict():
    d = load_catalogue().get(3).as_dict()
    assert d["start"] == "EP2" and d["end"] == "EP3"
    assert d["xT"][1] == pytest.approx(2 * PI)
    assert d["limits"]["u_max"] == 60.0
    json.dumps(d)  # serialisable


def test_reordered_catalogue_is_not_eulerian():
    cat = load_catalogue()
    trs = list(cat.transitions)
    trs[1], trs[2] = trs[2], trs[1]
    swapped = Catalogue("swapped", tuple(trs), "test")
    problems = swapped.chain_problems()
    assert problems and any("transition 3 starts at EP2" in p for p in problems)
    assert not swapped.is_eulerian_circuit()


def test_truncated_catalogue_is_not_eulerian():
    cat = load_catalogue()
    truncated = Catalogue("truncated", cat.transitions[:11], "test")
    assert truncated.chain_problems() == [
        "transition 1 starts at EP0 but transition 11 ends at EP3"
    ]
    assert not truncated.is_eulerian_circuit()
    assert not Catalogue("empty", (), "test").is_eulerian_circuit()


def test_closed_tour_that_misses_edges_is_not_eulerian():
    cat = load_catalogue()
    # 1 (EP0->EP1) and 8 (EP1->EP0): closed, chains, but only 2 of the 12 edges.
    tour = Catalogue("short", (cat.get(1), cat.get(8)), "test")
    assert tour.chain_problems() == []
    assert not tour.is_eulerian_circuit()
    # Repeating the full circuit twice chains too, but uses every edge twice.
    twice = Catalogue("twice", cat.transitions * 2, "test")
    assert twice.chain_problems() == []
    assert not twice.is_eulerian_circuit()


def test_builtin_file_reloaded_from_disk_is_identical(tmp_path):
    from importlib import resources

    text = resources.files("rdip").joinpath("data/transitions.toml").read_text()
    path = tmp_path / "copy.toml"
    path.write_text(text)
    mine, builtin = load_catalogue(path), load_catalogue()
    assert mine.source == str(path)
    assert mine.name == builtin.name
    assert [t.as_dict() for t in mine] == [t.as_dict() for t in builtin]
    assert mine.is_eulerian_circuit()


# ---- a user catalogue -------------------------------------------------------------------------


def test_user_catalogue_loads(tmp_path):
    trs = triangle()
    trs[0].update(
        end_turns=[0, 2, -1],
        alpha_bounds=[-4.0, 13.0],
        beta_bounds=[-7.0, 1.0],
        alpha_dot_max=20,
        beta_dot_max=30.5,
    )
    path = write_catalogue(tmp_path / "mine.toml", trs, {"schema": 1, "name": "my rig"})
    cat = load_catalogue(path)
    assert cat.name == "my rig" and cat.source == str(path) and len(cat) == 3
    first = cat.get(1)
    np.testing.assert_allclose(first.xT, [0, 4 * PI, -2 * PI, 0, 0, 0, 0], atol=1e-15)
    assert first.limits == Limits(1.5, 7.0, 50.0, (-4.0, 13.0), (-7.0, 1.0), 20.0, 30.5)
    assert cat.get(2).limits.u_max == 70.0 and cat.get(3).T == 1.8
    assert cat.chain_problems() == []
    assert not cat.is_eulerian_circuit()  # a tour, but only 3 of 12 edges


def test_user_catalogue_name_defaults_to_source(tmp_path):
    path = write_catalogue(tmp_path / "anon.toml", triangle(), {"schema": 1})
    assert load_catalogue(path).name == str(path)


def test_user_catalogue_that_does_not_chain_loads(tmp_path):
    trs = triangle()
    trs[1]["start"] = "EP2"
    cat = load_catalogue(write_catalogue(tmp_path / "cat.toml", trs))
    assert cat.chain_problems()[0] == "transition 2 starts at EP2 but transition 1 ends at EP3"


# ---- validation: one test per rule ------------------------------------------------------------


def test_unknown_top_level_key(tmp_path):
    path = write_catalogue(tmp_path / "cat.toml", triangle(), {"schema": 1, "author": "me"})
    catalogue_error(path, "unknown top-level key 'author'")


@pytest.mark.parametrize("schema", [0, 2, "1", None])
def test_wrong_schema_version(tmp_path, schema):
    top = {"name": "x"} if schema is None else {"schema": schema}
    path = write_catalogue(tmp_path / "cat.toml", triangle(), top)
    catalogue_error(path, "'schema' must be 1")


def test_no_transitions(tmp_path):
    path = write_catalogue(tmp_path / "cat.toml", [])
    catalogue_error(path, "[[transition]]")
    path.write_text("schema = 1\ntransition = []\n")
    catalogue_error(path, "[[transition]]")


def test_transition_not_a_table(tmp_path):
    path = tmp_path / "cat.toml"
    path.write_text("schema = 1\ntransition = [1, 2]\n")
    catalogue_error(path, "transition #1", "expected a table")


def test_unknown_key_in_a_transition(tmp_path):
    catalogue_error(bad_entry(tmp_path, 2, umax=3.0), "transition 2", "unknown key 'umax'")


@pytest.mark.parametrize("key", ["start", "end", "T", "theta_max", "theta_dot_max", "u_max"])
def test_missing_key(tmp_path, key):
    catalogue_error(bad_entry(tmp_path, 3, **{key: None}), "transition 3", f"missing key '{key}'")


def test_missing_number(tmp_path):
    catalogue_error(bad_entry(tmp_path, 2, number=None), "transition #2", "missing key 'number'")


@pytest.mark.parametrize("value", [1.5, "2", True, 0, -1, [2], 1000, 10**18])
def test_non_integer_number(tmp_path, value):
    msg = catalogue_error(bad_entry(tmp_path, 2, number=value), "'number'", "integer in [1, 999]")
    # Named by position when the number itself is unusable, by number otherwise.
    assert "transition #2" in msg or f"transition {value}" in msg


def test_duplicate_number(tmp_path):
    catalogue_error(
        bad_entry(tmp_path, 3, number=1), "transition number 1", "appears more than once"
    )


@pytest.mark.parametrize("key", ["start", "end"])
@pytest.mark.parametrize("value", ["EP4", "up-up", "", 3])
def test_unknown_ep_name(tmp_path, key, value):
    catalogue_error(bad_entry(tmp_path, 2, **{key: value}), "transition 2", f"'{key}'", "EP0")


def test_ep_name_is_case_insensitive(tmp_path):
    cat = load_catalogue(bad_entry(tmp_path, 1, start="ep0", end=" Ep3 "))
    assert (cat.get(1).start.name, cat.get(1).end.name) == ("EP0", "EP3")


def test_start_equals_end(tmp_path):
    catalogue_error(
        bad_entry(tmp_path, 2, start="EP1", end="EP1"), "transition 2", "'start'", "'end'", "EP1"
    )


@pytest.mark.parametrize(
    "key", ["T", "theta_max", "theta_dot_max", "u_max", "alpha_dot_max", "beta_dot_max"]
)
@pytest.mark.parametrize("value", [0.0, -1.0, 0, "2.5", True, math.nan, math.inf])
def test_non_positive_or_non_number_T_and_limits(tmp_path, key, value):
    catalogue_error(
        bad_entry(tmp_path, 3, **{key: value}), "transition 3", f"'{key}'", "positive number"
    )


@pytest.mark.parametrize("key", ["start_turns", "end_turns"])
@pytest.mark.parametrize("value", [[0, 1], [0, 1, 0, 0], [0, 1.0, 0], [0, True, 0], 1, "0,1,0"])
def test_malformed_turns(tmp_path, key, value):
    catalogue_error(
        bad_entry(tmp_path, 1, **{key: value}), "transition 1", f"'{key}'", "three integers"
    )


@pytest.mark.parametrize("key", ["alpha_bounds", "beta_bounds"])
@pytest.mark.parametrize(
    "value",
    [[1.0, -1.0], [1.0, 1.0], [0.0], [-1.0, 0.0, 1.0], ["a", 1.0], [math.nan, 1.0], 2.0, [True, 4]],
)
def test_malformed_bounds(tmp_path, key, value):
    catalogue_error(bad_entry(tmp_path, 2, **{key: value}), "transition 2", f"'{key}'", "lo < hi")


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"start_turns": [1, 0, 0]}, "start theta"),
        ({"end_turns": [-1, 0, 0]}, "end theta"),
        ({"theta_max": 6.0, "end_turns": [1, 0, 0]}, "end theta"),
    ],
)
def test_boundary_state_outside_theta_max(tmp_path, changes, needle):
    catalogue_error(bad_entry(tmp_path, 2, **changes), "transition 2", needle, "theta_max")


def test_theta_turn_within_a_wide_limit_is_accepted(tmp_path):
    cat = load_catalogue(bad_entry(tmp_path, 2, theta_max=7.0, end_turns=[1, 0, 0]))
    assert cat.get(2).xT[0] == pytest.approx(2 * PI)


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        # transition 1 is EP0 (alpha -pi) -> EP3 (alpha 0)
        ({"alpha_bounds": [-1.0, 1.0]}, "start alpha"),
        ({"alpha_bounds": [-4.0, -3.0]}, "end alpha"),
        ({"alpha_bounds": [-4.0, 4.0], "end_turns": [0, 1, 0]}, "end alpha"),
        ({"beta_bounds": [0.5, 1.0]}, "start beta"),
        ({"beta_bounds": [-4.0, 4.0], "start_turns": [0, 0, -1]}, "start beta"),
    ],
)
def test_boundary_state_outside_bounds(tmp_path, changes, needle):
    key = next(k for k in changes if k.endswith("_bounds"))
    catalogue_error(bad_entry(tmp_path, 1, **changes), "transition 1", needle, key)


def test_boundary_state_on_the_bounds_is_accepted(tmp_path):
    cat = load_catalogue(bad_entry(tmp_path, 1, alpha_bounds=[-PI, 0.0]))
    assert cat.get(1).limits.alpha_bounds == (-PI, 0.0)


def test_invalid_toml(tmp_path):
    path = tmp_path / "cat.toml"
    path.write_text("schema = 1\n[[transition]\nnumber = 1\n")
    catalogue_error(path, "not valid TOML")


def test_missing_file(tmp_path):
    catalogue_error(tmp_path / "nowhere.toml", "no such catalogue file")


def test_errors_are_rdip_and_value_errors(tmp_path):
    with pytest.raises(rdip.RdipError):
        load_catalogue(tmp_path / "nowhere.toml")
    with pytest.raises(ValueError):
        load_catalogue(tmp_path / "nowhere.toml")


@pytest.mark.parametrize("kind", ["binary", "directory"])
def test_unreadable_file(tmp_path, kind):
    path = tmp_path / "cat.toml"
    if kind == "binary":
        path.write_bytes(b"\xff\xfe schema = 1\n")
    else:
        path.mkdir()
    with pytest.raises(CatalogueError):
        load_catalogue(path)


# ---- physically meaningful ranges -------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("T", 1e300, "(0, 60] s"),
        ("T", 60.5, "(0, 60] s"),
        ("theta_max", 1e300, "(0, 62.8319] rad"),
        ("theta_dot_max", 1001.0, "(0, 1000] rad/s"),
        ("u_max", 1e300, "(0, 10000] rad/s^2"),
        ("u_max", 10**400, "(0, 10000] rad/s^2"),  # a TOML integer beyond the float range
        ("alpha_dot_max", math.inf, "(0, 1000] rad/s"),
        ("beta_dot_max", 1e4, "(0, 1000] rad/s"),
    ],
)
def test_T_and_limits_beyond_their_range(tmp_path, key, value, needle):
    msg = catalogue_error(
        bad_entry(tmp_path, 2, **{key: value}), "transition 2", f"'{key}'", needle
    )
    assert len(msg) < 200  # a huge value is clipped, the line stays readable


@pytest.mark.parametrize("key", ["T", "theta_dot_max", "u_max", "alpha_dot_max", "beta_dot_max"])
def test_range_ends_are_accepted(tmp_path, key):
    from rdip.feedforward.catalogue import RATE_MAX, T_MAX, U_MAX

    hi = {"T": T_MAX, "u_max": U_MAX}.get(key, RATE_MAX)
    tr = load_catalogue(bad_entry(tmp_path, 2, **{key: hi})).get(2)
    assert (tr.T if key == "T" else getattr(tr.limits, key)) == hi


@pytest.mark.parametrize("turns", [[0, 10**18, 0], [11, 0, 0], [0, 0, -11]])
@pytest.mark.parametrize("key", ["start_turns", "end_turns"])
def test_turns_beyond_ten(tmp_path, key, turns):
    catalogue_error(
        bad_entry(tmp_path, 2, theta_max=62.0, **{key: turns}),
        "transition 2",
        f"'{key}'",
        "[-10, 10]",
    )


def test_ten_turns_are_accepted_and_still_the_named_equilibrium(tmp_path):
    cat = load_catalogue(bad_entry(tmp_path, 1, theta_max=2 * PI * 10, end_turns=[10, -10, 10]))
    tr = cat.get(1)
    np.testing.assert_allclose(tr.xT[:3], [20 * PI, -20 * PI, 20 * PI], atol=1e-12)
    assert tr.end.name == "EP3"


@pytest.mark.parametrize("key", ["alpha_bounds", "beta_bounds"])
@pytest.mark.parametrize("value", [[-1e300, 1.0], [-1.0, 70.0]])
def test_bounds_beyond_eleven_turns(tmp_path, key, value):
    catalogue_error(bad_entry(tmp_path, 2, **{key: value}), "transition 2", f"'{key}'", "69.12")


@pytest.mark.parametrize(
    ("top", "needle"),
    [
        ({"schema": True}, "'schema' must be 1"),
        ({"schema": 1, "name": [1]}, "'name' must be a string"),
    ],
)
def test_top_level_types(tmp_path, top, needle):
    catalogue_error(write_catalogue(tmp_path / "cat.toml", triangle(), top), needle)


def test_builtin_catalogue_is_well_inside_the_ranges():
    from rdip.feedforward.catalogue import RATE_MAX, T_MAX, THETA_MAX, U_MAX

    for tr in load_catalogue():
        assert 0 < tr.T <= T_MAX / 10
        lim = tr.limits
        assert lim.theta_max <= THETA_MAX / 10 and lim.theta_dot_max <= RATE_MAX / 10
        assert lim.u_max <= U_MAX / 10
