"""The `rdip` entry point: build the parser from every command group, run the command, map
errors to exit codes.

Errors the user can act on are printed as one line `rdip: error: ...` with exit code 2; nothing
is printed as a traceback.
"""

from __future__ import annotations

import argparse
import sys

from rdip.core.errors import RdipError


class _Parser(argparse.ArgumentParser):
    """A parse error (a bad option value, a missing argument) is one line `rdip: error: ...`
    with exit code 2, like every other error (subcommand parsers share this class)."""

    def error(self, message: str):
        self.exit(2, f"rdip: error: {' '.join(message.split())}\n")


def build_parser() -> argparse.ArgumentParser:
    from rdip.cli import (
        animate,
        design,
        export,
        faults,
        hil,
        identify,
        info,
        robustness,
        solve,
        tour,
        virtual_rig,
    )

    parser = _Parser(
        prog="rdip",
        description="Transition control of a rotary double inverted pendulum: verified model, "
        "optimal feedforward, time-varying LQ tracking, 1 kHz closed-loop simulation.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in (
        info,
        solve,
        tour,
        robustness,
        design,
        hil,
        virtual_rig,
        faults,
        identify,
        export,
        animate,
    ):
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RdipError as e:
        print(f"rdip: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        sys.stderr.close()  # the reader (e.g. `head`) went away; that is not an error
        return 0
    except OSError as e:  # a file the command had to read or write: say which and why
        where = e.filename if e.filename is not None else "a file"
        print(f"rdip: error: {where}: {e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rdip: interrupted; no partial output was kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
