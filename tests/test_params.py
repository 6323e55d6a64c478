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
DEFAULT_HASH = "f4c2397704c9c577"
LENGTH_FIELDS = ("l1", "l2", "L1", "R1", "r1")


def write_params(
    path: Path,
    overrides: dict[str, str] | None = None,
    drop: tuple[str, ...] = (),
    extra: str = "",
    order: list[str] | None = None,
) -> Path:
    """Write a parameter file by hand: Table 1 values, `overrides` as raw TOML literals."""
    overrides = overrides or {}
    names = order if order is not None else list(Params.names())
    lines = []
    for n in names:
        if n in drop:
            continue
        lines.append(f"{n} = {overrides.get(n, repr(TABLE_1[n]))}")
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


def test_field_set_is_table_1():
    assert set(Params.names()) == set(TABLE_1)
    assert len(Params.names()) == 19


@pytest.mark.parametrize("name", list(TABLE_1))
def test_default_equals_table_1(name):
    assert getattr(Params(), name) == TABLE_1[name]


def test_default_equals_table_1_as_a_whole():
    assert Params() == Params(**TABLE_1)
    assert Params().as_dict() == TABLE_1
    np.testing.assert_array_equal(Params().vector(), np.array([TABLE_1[n] for n in Params.names()]))


def test_vector_round_trip():
    p = Params().replace(M1=0.2, r2=-0.01)
    assert Params.from_vector(p.vector()) == p
    with pytest.raises(ParamsError, match="expected 19 values, got 18"):
        Params.from_vector(p.vector()[:-1])


def test_fields_carry_units():
    units = {n: u for n, u, _ in Params.fields()}
    assert units["M1"] == "kg"
    assert units["Ixx1"] == "kg m^2"
    assert units["l1"] == "m"
    assert units["c1"] == "N m s/rad"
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
        n: v for n, v in TABLE_1.items() if n != "M2"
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
