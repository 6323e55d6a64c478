"""The `rdip` entry point: build the parser from every command group, run the command, map
errors to exit codes.

Errors the user can act on are printed as one line `rdip: error: ...` with exit code 2; nothing
is printed as a traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from rdip.core.errors import RdipError, Terminated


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
        library,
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
        library,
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


def _terminate(signum, _frame):
    raise Terminated(signum)


def _catch_termination() -> None:
    """SIGTERM and SIGHUP unwind the command like Ctrl-C (its outputs' stages removed on the
    way); only the main thread may set handlers (an embedding caller keeps its own)."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None and signal.getsignal(sig) in (signal.SIG_DFL, None):
                signal.signal(sig, _terminate)


def _quiet_shutdown() -> None:
    """Ignore a further Ctrl-C while the interpreter shuts down (the worker pools' joins would
    print a second one's traceback from threading._shutdown); SIGTERM and SIGHUP then end the
    process at once."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None:
                signal.signal(sig, signal.SIG_DFL)


def _quiet_unraisable() -> None:
    """A Ctrl-C (or SIGTERM, SIGHUP) that lands inside a finaliser or a weak reference's
    callback cannot propagate, and Python would print its traceback as "Exception ignored in
    ...": the command stops at the next interrupt check anyway, so that one is not printed.
    Every other unraisable exception is reported as before."""
    default = sys.unraisablehook

    def hook(unraisable) -> None:
        if not isinstance(unraisable.exc_value, KeyboardInterrupt | Terminated):
            default(unraisable)

    sys.unraisablehook = hook


OUTPUT_OPTIONS = ("out", "write_template", "link", "stats", "log")  # paths a command writes


def _check_output_paths(args) -> None:
    """Every output path given is one rdip may take as named: not empty, no `..` climbing back
    out of a folder it names, no unexpanded `~` (rdip.core.guards.check_path)."""
    from rdip.core.guards import check_path

    for name in OUTPUT_OPTIONS:
        value = getattr(args, name, None)
        if isinstance(value, str):
            check_path(value, f"--{name.replace('_', '-')}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    console = argv is None  # the `rdip` command itself, not a caller's main([...])
    if console:
        _catch_termination()
        _quiet_unraisable()
    try:
        _check_output_paths(args)
        return int(args.func(args) or 0)
    except RdipError as e:
        print(f"rdip: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        sys.stderr.close()  # the reader (e.g. `head`) went away; that is not an error
        return 0
    except OSError as e:  # a file the command had to read or write: say which and why
        where = e.filename if e.filename is not None else f"rdip {args.command}"
        print(f"rdip: error: {where}: {e.strerror or e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if console:
            _quiet_shutdown()
        print("rdip: interrupted; no partial output was kept", file=sys.stderr)
        return 130
    except Terminated as e:
        if console:
            _quiet_shutdown()
        name = signal.Signals(e.signum).name
        print(f"rdip: stopped by {name}; no partial output was kept", file=sys.stderr)
        return 128 + e.signum


if __name__ == "__main__":
    sys.exit(main())
