"""The Python <-> C interface, declared once (rdip.export.c_interface, rdip.link.c_interface,
made into C and ctypes by rdip.core.cdecl):

  current   the checked-in generated headers are what the descriptions make now
            (`python -m rdip.export.c_headers --write` rewrites them)
  layout    the C compiler lays every described struct out as its ctypes class does: sizes
            and offsets, in the float (export) and double (simulator) builds and the link's
  no copies no ctypes Structure or Union is declared by hand anywhere else
"""

from __future__ import annotations

import ctypes
import dataclasses
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from rdip.core import cdecl
from rdip.core.cbuild import compiler
from rdip.experiment.flight import compiled
from rdip.export import c_headers
from rdip.export import c_interface as ci
from rdip.link import c_interface as li
from rdip.link import c_link

ROOT = Path(__file__).parents[1]


def test_the_generated_headers_are_current():
    files = c_headers.generated_files()
    assert {p.name for p in files} == {
        "rdip_controller_types.h",
        "rdip_loop.h",
        "rdip_link_types.h",
    }
    for path, text in files.items():
        assert path.read_text() == text, f"{path} is stale: {cdecl.REGENERATE}"
        assert "do not edit" in text.splitlines()[0]
    assert c_headers.main([]) == 0  # --check


def test_the_check_names_a_stale_header(tmp_path, monkeypatch, capsys):
    stale = tmp_path / "x.h"
    stale.write_text("old\n")
    monkeypatch.setattr(c_headers, "generated_files", lambda: {stale: "new\n"})
    assert c_headers.main(["--check"]) == 1
    err = capsys.readouterr().err
    assert f"{stale} is not current: python -m rdip.export.c_headers --write" in err
    assert c_headers.main(["--write"]) == 0 and stale.read_text() == "new\n"
    assert c_headers.main([]) == 0


def test_no_struct_is_mirrored_by_hand():
    pattern = re.compile(r"class \w+\((?:ctypes\.|C\.)?(?:Structure|Union|LittleEndianStructure)\)")
    hand = [
        str(p.relative_to(ROOT))
        for p in [
            *ROOT.glob("src/**/*.py"),
            *ROOT.glob("tests/*.py"),
            *ROOT.glob("benchmarks/*.py"),
        ]
        if pattern.search(p.read_text())
    ]
    assert hand == []


def _lengths(defines, values: dict) -> dict[str, int]:
    """The integer constants of `defines` (C expressions of earlier ones evaluated) by name."""
    out = dict(values)
    for d in defines:
        if isinstance(d, cdecl.Define) and d.name not in out and d.kind != "real":
            v = d.value
            out[d.name] = eval(v, {}, dict(out)) if d.kind == "text" else v
    return out


def _layout_program(structs, classes) -> str:
    """C that prints each struct's size and each ctypes field's offset, as "name size" lines."""
    lines = []
    for s in structs:
        cls = classes[s.name]
        lines.append(f'printf("{s.name} %zu\\n", sizeof({s.name}));')
        for name, _ in cls._fields_:
            lines.append(f'printf("{s.name}.{name} %zu\\n", offsetof({s.name}, {name}));')
    return "\n    ".join(lines)


def _expected(structs, classes) -> dict[str, int]:
    """The ctypes classes' sizes (of whole structs) and offsets, as _layout_program's lines."""
    out = {}
    for s in structs:
        cls = classes[s.name]
        if s.mirror is None:
            out[s.name] = ctypes.sizeof(cls)
        out.update({f"{s.name}.{n}": getattr(cls, n).offset for n, _ in cls._fields_})
    return out


def _run(tmp: Path, includes: str, structs, classes, flags=()) -> dict[str, int]:
    src = tmp / "layout.c"
    src.write_text(
        f"#include <stddef.h>\n#include <stdio.h>\n{includes}\n"
        f"int main(void)\n{{\n    {_layout_program(structs, classes)}\n    return 0;\n}}\n"
    )
    exe = tmp / "layout"
    cc = compiler()
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror", *flags, str(src), "-o", str(exe)], check=True)  # fmt: skip
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return {k: int(v) for k, v in (line.split() for line in out.splitlines())}


def _controller_folder(tmp: Path, real: str, max_dir: int) -> None:
    """The controller's headers with a rdip_tables.h of the constants and table types only."""
    for name in ci.CONTROLLER_SOURCES:
        shutil.copy(ci.C_SRC / name, tmp)
    ctl = compiled._default_settings()
    tables = "\n\n".join(
        [
            cdecl.c_defines((ci.NX_DEFINE, ci.DT_DEFINE), real, {"RDIP_DT": 1e-3}),
            ci.controller_defines(real, ctl, max_dir),
            ci.tables_types(real),
        ]
    )
    sim = '\n#include "rdip_sim.h"' if real == "double" else ""
    (tmp / "rdip_tables.h").write_text(f"#ifndef T_H\n#define T_H\n{tables}{sim}\n#endif\n")


@pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or $CC)")
@pytest.mark.parametrize("real", ["float", "double"])
def test_the_compiler_lays_the_controller_out_as_the_description(tmp_path, real):
    max_dir = 12
    _controller_folder(tmp_path, real, max_dir)
    classes, flags, includes = ci.FLOAT, (), '#include "rdip_controller.h"'
    structs = [ci.FAULT, ci.CTRL, ci.ADAPTIVE, ci.PHASE]
    if real == "double":
        classes, flags = ci.DOUBLE, ("-DRDIP_SIM", "-DRDIP_REAL_DOUBLE")
        for src in ci.C_LOOP.glob("*.h"):
            shutil.copy(src, tmp_path)
        structs.append(ci.LOOP)
        includes = '#include "rdip_loop.h"'
    got = _run(tmp_path, includes, structs, classes, flags)
    want = _expected(structs, classes)
    assert {k: got[k] for k in want} == want
    # the whole of rdip_ctrl_t, beyond the part the bindings read: its size
    lengths = _lengths((*ci.CONTROLLER_DEFINES, *ci.RINGS), {**ci.LENGTHS, "RDIP_MAX_DIR": max_dir})
    whole = dataclasses.replace(ci.CTRL, mirror=None)
    defined = frozenset({"RDIP_SIM"}) if real == "double" else frozenset()
    real_t = ctypes.c_double if real == "double" else ctypes.c_float
    cls = cdecl.ctypes_structs((ci.FAULT, ci.ARM, whole), real_t, lengths, defined)["rdip_ctrl_t"]
    assert got["rdip_ctrl_t"] == ctypes.sizeof(cls)


@pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or $CC)")
def test_the_compiler_lays_the_link_out_as_the_description(tmp_path):
    for h in c_link.HEADERS:
        shutil.copy(h, tmp_path)
    got = _run(tmp_path, '#include "rdip_link.h"', li.STRUCTS, li.CLASSES)
    assert got == _expected(li.STRUCTS, li.CLASSES)  # every struct whole


def test_the_descriptions_take_their_values_from_the_owners():
    from rdip.feedback import supervisor as S
    from rdip.link import messages as m

    by_name = {d.name: d for d in ci.CONTROLLER_DEFINES if isinstance(d, cdecl.Define)}
    assert by_name["RDIP_HISTORY"].value == S.HISTORY
    assert by_name["RDIP_RATE_NOISE_GAIN"].value == S.RATE_NOISE_GAIN
    link = {d.name: d for d in li.DEFINES if isinstance(d, cdecl.Define)}
    assert link["RDIP_MAX_FRAME"].value == m.MAX_FRAME
    assert link["RDIP_SAMPLE_SIZE"].value == m.LAYOUTS[m.SAMPLE].size
    assert [c_link.STATES, c_link.E_MODE] == [li.STATES, -len(li.ERRORS)]
