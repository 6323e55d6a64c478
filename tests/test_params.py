"""Params: the paper's Table 1 values, TOML files, the content hash, and every validation rule."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import rdip
from rdip import Params, ParamsError

# The paper's Table 1, copied literally (SI units).
TABLE_1 = {
    "M1": 0.187,
    "M2": 0.132,
    "Ixx1": 1.0415e-3,
    "Ixx2": 8.8210e-4,
    "Iyy1": 4.3569e-3,
    "Iyy2": 4.9793e-3,
    "Izz1": 3.3179e-3,
    "Izz2": 4.8178e-3,
    "Ixz1": 3.7770e-4,
    "Ixz2": 1.9823e-4,
    "l1": 0.072,
    "l2": 0.133,
    "c1": 2.41e-6,
    "c2": 1.09e-6,
    "L1": 0.1645,
    "R1": 0.1625,
    "r1": 0.1597,
    "r2": 0.0209,
    "g": 9.81,
}
# The Coulomb friction fields came later (optional: 0 when a file leaves them out).
COULOMB = {"fc1": 0.0, "fc2": 0.0}
ALL = TABLE_1 | COULOMB
DEFAULT_HASH = "f4c2397704c9c577"
LENGTH_FIELDS = ("l1", "l2", "L1", "R1", "r1")


def write_params(
    path: Path,
    overrides: dict[str, str] | None = None,
    drop: tuple[str, ...] = (),
    extra: str = "",
    order: list[str] | None = None,
) -> Path:
    """Write a parameter file by hand: Table 1 values (the paper's 19 fields, no Coulomb
    friction unless `order` names it), `overrides` as raw TOML literals."""
    overrides = overrides or {}
    names = order if order is not None else list(TABLE_1)
    lines = []
    for n in names:
        if n in drop:
            continue
        lines.append(f"{n} = {overrides.get(n, repr(ALL[n]))}")
    for n, v in overrides.items():
        if n not in names:
            lines.append(f"{n} = {v}")
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def load_error(path: Path) -> str:
    with pytest.raises(ParamsError) as exc:
        Params.from_toml(path)
    msg = str(exc.value)
    assert str(path) in msg, msg
    assert "\n" not in msg
    return msg


# ---- defaults -------------------------------------------------------------------------------


def test_field_set_is_table_1_and_the_coulomb_friction():
    assert set(Params.names()) == set(TABLE_1) | {"fc1", "fc2"}
    assert len(Params.names()) == 21
    assert Params.names()[16:20] == ("c1", "c2", "fc1", "fc2")  # friction together


@pytest.mark.parametrize("name", list(TABLE_1))
def test_default_equals_table_1(name):
    assert getattr(Params(), name) == TABLE_1[name]


def test_default_equals_table_1_as_a_whole():
    assert Params() == Params(**TABLE_1) == Params(**ALL)
    assert Params().as_dict() == ALL
    np.testing.assert_array_equal(Params().vector(), np.array([ALL[n] for n in Params.names()]))


def test_vector_round_trip():
    p = Params().replace(M1=0.2, r2=-0.01)
    assert Params.from_vector(p.vector()) == p
    with pytest.raises(ParamsError, match="expected 21 values, got 20"):
        Params.from_vector(p.vector()[:-1])


def test_fields_carry_units():
    units = {n: u for n, u, _ in Params.fields()}
    assert units["M1"] == "kg"
    assert units["Ixx1"] == "kg m^2"
    assert units["l1"] == "m"
    assert units["c1"] == "N m s/rad"
    assert units["fc1"] == units["fc2"] == "N m"
    assert units["g"] == "m/s^2"


def test_frozen():
    p = Params()
    with pytest.raises(AttributeError):
        p.M1 = 1.0  # type: ignore[misc]


# ---- files and hash -------------------------------------------------------------------------


def test_toml_round_trip_default(tmp_path):
    path = tmp_path / "rig.toml"
    Params().to_toml(path)
    back = Params.from_toml(path)
    assert back == Params()
    assert back.content_hash() == Params().content_hash() == DEFAULT_HASH
    assert DEFAULT_HASH in path.read_text()  # the header records the hash


def test_toml_round_trip_awkward_values(tmp_path):
    rng = np.random.default_rng(1)
    p = Params().replace(
        M1=0.1 + 0.2,  # 0.30000000000000004: needs the shortest round-trip repr
        l2=float(0.133 * (1 + rng.uniform(-0.1, 0.1))),
        r2=-1.0 / 3.0,
        c1=0.0,
        Ixz2=-1.9823e-4,
        g=9.80665,
    )
    path = tmp_path / "sub" / "rig.toml"  # parent folder is created
    p.to_toml(path, provenance={"source": "test", "n_runs": 3})
    back = Params.from_toml(path)
    assert back == p
    assert back.content_hash() == p.content_hash() != DEFAULT_HASH


def test_default_hash_is_pinned():
    assert Params().content_hash() == DEFAULT_HASH
    assert Params(**TABLE_1).content_hash() == DEFAULT_HASH
    assert re.fullmatch("[0-9a-f]{16}", Params().replace(M1=0.2).content_hash())  # 64-bit hex


@pytest.mark.parametrize("name", list(TABLE_1))
def test_hash_changes_with_every_field(name):
    value = TABLE_1[name] * (1 + 1e-9)
    p = Params().replace(**{name: value})
    assert p != Params()
    assert p.content_hash() != DEFAULT_HASH


def test_hashes_of_single_field_changes_are_all_distinct():
    hashes = {Params().replace(**{n: TABLE_1[n] * 1.0001}).content_hash() for n in TABLE_1}
    hashes.add(DEFAULT_HASH)
    assert len(hashes) == len(TABLE_1) + 1


def test_hash_independent_of_key_order(tmp_path):
    rng = np.random.default_rng(7)
    order = list(rng.permutation(list(Params.names())))
    assert order != list(Params.names())
    path = write_params(tmp_path / "shuffled.toml", order=order)
    p = Params.from_toml(path)
    assert p == Params()
    assert p.content_hash() == DEFAULT_HASH


def test_int_values_are_accepted(tmp_path):
    p = Params.from_toml(write_params(tmp_path / "p.toml", {"g": "10"}))
    assert p.g == 10.0 and isinstance(p.g, float)


def test_provenance_table_is_accepted_and_ignored(tmp_path):
    extra = (
        '\n[provenance]\nsource = "identified 2025-01-01"\nruns = [1, 2, 3]\nM1 = "not a number"\n'
    )
    p = Params.from_toml(write_params(tmp_path / "p.toml", extra=extra))
    assert p == Params()
    assert p.content_hash() == DEFAULT_HASH


def test_replace_changes_only_the_named_field():
    p = Params().replace(M2=0.2)
    assert p.M2 == 0.2
    assert {n: v for n, v in p.as_dict().items() if n != "M2"} == {
        n: v for n, v in ALL.items() if n != "M2"
    }


def test_replace_unknown_field_errors():
    with pytest.raises(ParamsError, match="Mass1"):
        Params().replace(Mass1=1.0)


def test_replace_is_validated():
    with pytest.raises(ParamsError, match="'M1'"):
        Params().replace(M1=-1.0)


@pytest.mark.parametrize("value", [0.0, -0.0209, -0.5])
def test_r2_zero_or_negative_is_accepted(tmp_path, value):
    assert Params().replace(r2=value).r2 == value
    p = Params.from_toml(write_params(tmp_path / "p.toml", {"r2": repr(value)}))
    assert p.r2 == value


def test_zero_damping_and_negative_products_are_accepted():
    p = Params().replace(c1=0.0, c2=0.0, Ixz1=-3.777e-4, Ixz2=0.0)
    assert (p.c1, p.c2, p.Ixz1, p.Ixz2) == (0.0, 0.0, -3.777e-4, 0.0)


def test_equal_params_have_equal_hashes_signed_zero():
    a, b = Params().replace(r2=0.0), Params().replace(r2=-0.0)
    assert a == b
    assert a.content_hash() == b.content_hash()


# ---- validation: one test per rule ----------------------------------------------------------


def test_unknown_key(tmp_path):
    msg = load_error(write_params(tmp_path / "p.toml", {"Mass3": "1.0"}))
    assert "unknown key 'Mass3'" in msg


def test_unknown_table_is_an_unknown_key(tmp_path):
    msg = load_error(write_params(tmp_path / "p.toml", extra="\n[extras]\nx = 1\n"))
    assert "'extras'" in msg


@pytest.mark.parametrize("name", ["M1", "Ixz2", "r2", "g"])
def test_missing_key(tmp_path, name):
    msg = load_error(write_params(tmp_path / "p.toml", drop=(name,)))
    assert f"missing key '{name}'" in msg


@pytest.mark.parametrize("literal", ['"0.187"', "true", "false", "[0.187]", "{ v = 0.187 }"])
def test_non_number(tmp_path, literal):
    msg = load_error(write_params(tmp_path / "p.toml", {"M1": literal}))
    assert "'M1'" in msg and "number" in msg


def test_non_number_in_constructor():
    with pytest.raises(ParamsError, match="'l2'"):
        Params(l2="0.133")  # type: ignore[arg-type]
    with pytest.raises(ParamsError, match="'c1'"):
        Params(c1=True)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["M2", "Ixz1", "r2", "c2"])
@pytest.mark.parametrize("literal", ["nan", "+nan", "-nan"])
def test_nan(tmp_path, name, literal):
    msg = load_error(write_params(tmp_path / "p.toml", {name: literal}))
    assert f"'{name}'" in msg and "finite" in msg


@pytest.mark.parametrize("name", ["L1", "Ixz2", "r2", "g"])
@pytest.mark.parametrize("literal", ["inf", "+inf", "-inf"])
def test_inf(tmp_path, name, literal):
    msg = load_error(write_params(tmp_path / "p.toml", {name: literal}))
    assert f"'{name}'" in msg and "finite" in msg


def test_nan_and_inf_in_constructor():
    for bad in (math.nan, math.inf, -math.inf, np.float64("nan")):
        with pytest.raises(ParamsError, match=r"'r1'.*finite"):
            Params().replace(r1=bad)


@pytest.mark.parametrize("name", ["M1", "M2"])
@pytest.mark.parametrize("value", ["0.0", "-0.187"])
def test_non_positive_mass(tmp_path, name, value):
    msg = load_error(write_params(tmp_path / "p.toml", {name: value}))
    assert f"'{name}'" in msg and "mass" in msg and "> 0" in msg


@pytest.mark.parametrize("name", LENGTH_FIELDS)
@pytest.mark.parametrize("value", ["0.0", "-0.01"])
def test_non_positive_length(tmp_path, name, value):
    msg = load_error(write_params(tmp_path / "p.toml", {name: value}))
    assert f"'{name}'" in msg and "length" in msg and "> 0" in msg


@pytest.mark.parametrize("value", ["0.0", "-9.81"])
def test_non_positive_gravity(tmp_path, value):
    msg = load_error(write_params(tmp_path / "p.toml", {"g": value}))
    assert "'g'" in msg and "> 0" in msg


@pytest.mark.parametrize("name", ["c1", "c2"])
def test_negative_damping(tmp_path, name):
    msg = load_error(write_params(tmp_path / "p.toml", {name: "-1e-6"}))
    assert f"'{name}'" in msg and ">= 0" in msg


@pytest.mark.parametrize("name", ["Ixx1", "Iyy1", "Izz1", "Ixx2", "Iyy2", "Izz2"])
@pytest.mark.parametrize("value", ["0.0", "-1e-3"])
def test_non_positive_principal_inertia(tmp_path, name, value):
    msg = load_error(write_params(tmp_path / "p.toml", {name: value}))
    assert f"'{name}'" in msg and "inertia" in msg and "> 0" in msg


@pytest.mark.parametrize(("k", "ixz"), [("1", "2e-3"), ("1", "-2e-3"), ("2", "2.1e-3")])
def test_inertia_tensor_not_positive_definite(tmp_path, k, ixz):
    # Ixx1 Izz1 = 3.46e-6 < (2e-3)^2; Ixx2 Izz2 = 4.25e-6 < (2.1e-3)^2.
    msg = load_error(write_params(tmp_path / "p.toml", {f"Ixz{k}": ixz}))
    assert f"Ixz{k}" in msg and "positive definite" in msg and f"pendulum {k}" in msg


def test_inertia_tensor_positive_definite_boundary_is_rejected():
    ixz = math.sqrt(TABLE_1["Ixx1"] * TABLE_1["Izz1"]) * (1 + 1e-6)
    with pytest.raises(ParamsError, match="Ixz1"):
        Params().replace(Ixz1=ixz)


@pytest.mark.parametrize(
    ("k", "overrides"),
    [
        ("1", {"Iyy1": "5e-3"}),  # Iyy1 > Ixx1 + Izz1 = 4.3594e-3
        ("2", {"Iyy2": "6e-3"}),  # Iyy2 > Ixx2 + Izz2 = 5.6999e-3
        ("2", {"Izz2": "1e-2"}),  # Izz2 > Ixx2 + Iyy2
        ("1", {"Ixx1": "1e-2", "Iyy1": "1e-3", "Izz1": "1e-3", "Ixz1": "0.0"}),
    ],
)
def test_triangle_inequality_violation(tmp_path, k, overrides):
    msg = load_error(write_params(tmp_path / "p.toml", overrides))
    assert "triangle inequality" in msg and f"Iyy{k}" in msg and f"pendulum {k}" in msg


def test_triangle_inequality_uses_principal_moments():
    # The diagonal (1, 0.1, 1) e-3 satisfies every triangle inequality, but with Ixz = 0.9e-3
    # the principal moments are (0.1, 0.1, 1.9) e-3, which no rigid body has.
    diag = {"Ixx2": 1e-3, "Iyy2": 1e-4, "Izz2": 1e-3}
    assert Params().replace(**diag, Ixz2=0.0).Iyy2 == 1e-4
    with pytest.raises(ParamsError, match=r"pendulum 2.*triangle inequality"):
        Params().replace(**diag, Ixz2=9e-4)


def test_invalid_toml_syntax(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("M1 = 0.187\nM2 = = 0.132\n")
    msg = load_error(path)
    assert "not valid TOML" in msg


def test_duplicate_key_is_invalid_toml(tmp_path):
    path = write_params(tmp_path / "dup.toml", extra="M1 = 0.2\n")
    msg = load_error(path)
    assert "not valid TOML" in msg


def test_missing_file(tmp_path):
    msg = load_error(tmp_path / "nowhere.toml")
    assert "no such parameter file" in msg


def test_errors_are_rdip_and_value_errors(tmp_path):
    with pytest.raises(rdip.RdipError):
        Params.from_toml(tmp_path / "nowhere.toml")
    with pytest.raises(ValueError):
        Params(M1=-1.0)


def test_directory_instead_of_file(tmp_path):
    with pytest.raises(ParamsError):
        Params.from_toml(tmp_path)


# ---- plausible ranges (tabletop to lab scale) ---------------------------------------------------

RANGE_CASES = [
    # (field, TOML literal, what the message must contain)
    ("l1", "1e300", "[0.001, 5] m"),
    ("L1", "1e-9", "[0.001, 5] m"),
    ("R1", "6.0", "[0.001, 5] m"),
    ("M1", "1e6", "[0.001, 50] kg"),
    ("M2", "0.0009", "[0.001, 50] kg"),
    ("r2", "-5.5", "[-5, 5] m"),
    ("g", "1e-300", "[1, 30] m/s^2"),
    ("g", "0.5", "[1, 30] m/s^2"),
    ("g", "31.0", "[1, 30] m/s^2"),
    ("Ixx1", "1e300", "kg m^2"),
    ("Ixz2", "1e300", "[-1250, 1250] kg m^2"),
]


@pytest.mark.parametrize(("name", "literal", "needle"), RANGE_CASES)
def test_value_outside_its_range_names_field_value_and_range(tmp_path, name, literal, needle):
    msg = load_error(write_params(tmp_path / "p.toml", {name: literal}))
    assert f"field '{name}'" in msg and f"{float(literal):g}" in msg and needle in msg, msg


@pytest.mark.parametrize("kind", ["mass", "length", "offset", "gravity"])
def test_range_ends_are_accepted_and_just_beyond_refused(kind):
    from rdip.core.params import RANGES

    r = RANGES[kind]
    name = next(
        n for n in Params.names() if Params.__dataclass_fields__[n].metadata["kind"] == kind
    )
    for v in (r.lo, r.hi):
        changes = {name: v}
        if kind == "mass":  # keep the inertias' radius of gyration plausible for the new mass
            k = name[-1]
            changes.update(
                {
                    f"I{a}{k}": getattr(Params(), f"I{a}{k}") * v / getattr(Params(), name)
                    for a in ("xx", "yy", "zz", "xz")
                }
            )
        assert getattr(Params().replace(**changes), name) == v
    for v in (r.lo - 1e-6 * max(abs(r.lo), 1), r.hi * (1 + 1e-6)):
        with pytest.raises(ParamsError, match=rf"'{name}'.*{re.escape(r.text())}"):
            Params().replace(**{name: v})


def test_every_field_has_a_range_in_its_metadata_and_the_default_is_inside():
    p = Params()
    for name, r in Params.ranges().items():
        meta = Params.__dataclass_fields__[name].metadata
        assert meta["range"] is r and r.why
        lo, hi = p.accepted(name)
        assert r.lo <= lo <= getattr(p, name) <= hi <= r.hi, name
    assert p.content_hash() == DEFAULT_HASH


@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"Ixx1": 1e3}, "radius of gyration sqrt(I/M1) = 73.1 m"),  # 1e3 kg m^2 on 0.187 kg
        ({"Iyy2": 1e-9}, "radius of gyration sqrt(I/M2) = 0.087 mm"),
        # Table 1's pendulum 1 in kg cm^2 (x 1e4): a unit slip, refused with the hint.
        ({f"I{a}1": TABLE_1[f"I{a}1"] * 1e4 for a in ("xx", "yy", "zz", "xz")}, "kg cm^2"),
    ],
)
def test_inertia_inconsistent_with_the_mass(changes, needle):
    with pytest.raises(ParamsError) as exc:
        Params().replace(**changes)
    assert needle in str(exc.value) and "[0.1 mm, 5 m]" in str(exc.value)


def test_inertia_range_follows_the_mass():
    # The same inertias fit a 50 kg pendulum (radius of gyration 4.6 mm) and a 1 g one (1 m).
    assert Params().replace(M1=50.0).M1 == 50.0
    assert Params().replace(M1=1e-3).M1 == 1e-3
    lo, hi = Params().accepted("Ixx1")
    assert lo == pytest.approx(0.187 * 1e-8) and hi == pytest.approx(0.187 * 25)


def test_critical_damping_is_where_the_hanging_pendulum_stops_oscillating():
    """The formula 2 sqrt((Ixx + M l^2) M g l) against the model: pendulum 1 alone (pendulum 2
    scaled away) hanging at EP0 has a double real pole at c1 = critical, complex poles below,
    two distinct real poles above."""
    from rdip.core.equilibria import analyse_equilibrium, equilibria
    from rdip.core.params import critical_damping
    from rdip.identify.synthetic import pendulum2_removed

    crit = critical_damping(Params(), "1")
    J = TABLE_1["Ixx1"] + TABLE_1["M1"] * TABLE_1["l1"] ** 2
    wn = math.sqrt(TABLE_1["M1"] * 9.81 * TABLE_1["l1"] / J)

    def pendulum1_poles(factor):
        p = pendulum2_removed(Params().replace(c1=factor * crit))
        ev = analyse_equilibrium(equilibria()[0], p).eigenvalues
        return ev[np.abs(ev.real) > 1.0]  # the arm's zeros and pendulum 2's light mode aside

    below, at, above = (pendulum1_poles(f) for f in (0.9, 1.0, 1.1))
    assert np.abs(below.imag).max() > 0.3 * np.abs(below.real).max()
    assert np.abs(at.imag).max() < 1e-3 * wn
    np.testing.assert_allclose(at.real, -wn, rtol=1e-3)  # the double pole -c/(2J) = -wn
    assert np.abs(above.imag).max() == 0 and np.ptp(above.real) > 1.0


@pytest.mark.parametrize("k", ["1", "2"])
def test_damping_beyond_a_hundred_times_critical(tmp_path, k):
    from rdip.core.params import critical_damping

    crit = critical_damping(Params(), k)
    assert Params().replace(**{f"c{k}": 99 * crit}).content_hash()
    msg = load_error(write_params(tmp_path / "p.toml", {f"c{k}": "1e300"}))
    assert f"field 'c{k}' = 1e+300 N m s/rad" in msg and f"[0, {100 * crit:.3g}] N m s/rad" in msg


def test_toml_integer_beyond_the_float_range(tmp_path):
    msg = load_error(write_params(tmp_path / "p.toml", {"M1": "1" + "0" * 400}))
    assert "'M1'" in msg and "[0.001, 50] kg" in msg and len(msg) < 300


def test_without_ranges_is_for_models_that_are_no_rig():
    from rdip.identify.synthetic import REMOVED_SCALE, pendulum2_removed

    light = pendulum2_removed(Params())
    assert light.M2 == pytest.approx(TABLE_1["M2"] * REMOVED_SCALE)
    with pytest.raises(ParamsError, match="'M2'"):
        light.replace(M1=0.2)  # replace validates the ranges again
    values = {**Params().as_dict(), "Ixz1": 1.0}
    with pytest.raises(ParamsError, match="positive definite"):
        Params.without_ranges(**values)  # the rigid-body checks still apply
    with pytest.raises(ParamsError, match=r"'l1'.*finite"):
        Params.without_ranges(**{**Params().as_dict(), "l1": math.nan})


def test_template_states_every_range(tmp_path):
    from rdip.core.params import range_text

    text = Params().to_toml_text()
    for name in Params.names():
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{name} "))
        assert f"accepted {range_text(name)}" in line
    assert "content hash of these values: " + DEFAULT_HASH in text


# ---- Coulomb friction: optional fields, the hash of before -------------------------------------


def test_a_file_without_the_coulomb_fields_loads_with_zero_and_the_hash_of_before(tmp_path):
    p = Params.from_toml(write_params(tmp_path / "old.toml"))  # the 19 fields of Table 1
    assert p.fc1 == p.fc2 == 0.0 and p == Params()
    assert p.content_hash() == DEFAULT_HASH
    assert Params.from_mapping(dict(TABLE_1)).content_hash() == DEFAULT_HASH


def test_zero_coulomb_friction_keeps_every_hash_and_nonzero_changes_it():
    """The hash of a parameter set with fc1 = fc2 = 0 is what it was before the fields existed
    (caches, run folders and tests key on it): the pinned default, and another rig's too (its
    hash computed here the old way, over the 19 fields only)."""
    import hashlib
    import json

    other = Params().replace(M1=0.2, c2=0.0)
    old_way = json.dumps({n: repr(float(getattr(other, n)) + 0.0) for n in TABLE_1}, sort_keys=True)
    assert other.content_hash() == hashlib.sha256(old_way.encode()).hexdigest()[:16]
    assert Params().replace(fc1=0.0, fc2=-0.0).content_hash() == DEFAULT_HASH
    hashes = {Params().replace(**{n: 1e-5}).content_hash() for n in ("fc1", "fc2")}
    assert len(hashes) == 2 and DEFAULT_HASH not in hashes
    assert Params().replace(fc1=1e-5).content_hash() != Params().replace(fc1=2e-5).content_hash()


def test_coulomb_friction_round_trips_through_a_file(tmp_path):
    p = Params().replace(fc1=1.25e-5, fc2=3e-6)
    path = tmp_path / "rig.toml"
    p.to_toml(path)
    back = Params.from_toml(path)
    assert back == p and back.content_hash() == p.content_hash() != DEFAULT_HASH
    text = path.read_text()
    assert "fc1   = 1.25e-05" in text and "[N m] Coulomb friction torque of joint 1" in text


@pytest.mark.parametrize("name", ["fc1", "fc2"])
def test_negative_coulomb_friction(tmp_path, name):
    msg = load_error(write_params(tmp_path / "p.toml", {name: "-1e-6"}))
    assert f"'{name}'" in msg and ">= 0" in msg and "N m" in msg


@pytest.mark.parametrize("k", ["1", "2"])
def test_coulomb_friction_beyond_the_gravity_torque(tmp_path, k):
    """At most a tenth of M g l, the gravity torque of the pendulum alone held horizontal:
    beyond it the pendulum would stop anywhere within 5.7 degrees of hanging."""
    from rdip.core.params import gravity_torque

    hold = TABLE_1[f"M{k}"] * TABLE_1["g"] * TABLE_1[f"l{k}"]
    assert gravity_torque(Params(), k) == pytest.approx(hold)
    assert Params().accepted(f"fc{k}") == (0.0, pytest.approx(0.1 * hold))
    assert Params().replace(**{f"fc{k}": 0.099 * hold}).content_hash()
    msg = load_error(write_params(tmp_path / "p.toml", {f"fc{k}": repr(0.101 * hold)}))
    assert f"field 'fc{k}'" in msg and f"[0, {0.1 * hold:.3g}] N m" in msg and "0.101 x" in msg
