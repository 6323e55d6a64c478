"""The C headers generated from the C interface's descriptions and checked in: which they are
and keeping them current. `python -m rdip.export.c_headers --write` rewrites those that differ
from what the descriptions make now; `--check` (the default) exits 1 naming them
(tests/test_c_interface.py fails the same way). The descriptions: rdip.export.c_interface
(the controller's state, the compiled loop) and rdip.link.c_interface (the link's rig side).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rdip.core.cdecl import REGENERATE
from rdip.export import c_interface
from rdip.link import c_interface as link_interface


def generated_files() -> dict[Path, str]:
    """Every checked-in generated header: path -> the text its description makes now."""
    return {**c_interface.generated(), **link_interface.generated()}


def stale() -> list[Path]:
    """The generated headers whose checked-in text is not what their description makes."""
    return [p for p, text in generated_files().items() if not p.exists() or p.read_text() != text]


def main(argv: list[str] | None = None) -> int:
    """`--write`: rewrite the stale headers; `--check` (default): exit 1 naming them."""
    ap = argparse.ArgumentParser(prog=f"python -m {__name__}", description=__doc__)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="rewrite the stale headers")
    mode.add_argument("--check", action="store_true", help="exit 1 while one is stale")
    args = ap.parse_args(argv)
    want = generated_files()
    for path in stale():
        if args.write:
            path.write_text(want[path])
            print(f"wrote {path}")
        else:
            print(f"{path} is not current: {REGENERATE}", file=sys.stderr)
    return 0 if args.write or not stale() else 1


if __name__ == "__main__":
    raise SystemExit(main())
