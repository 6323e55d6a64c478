"""Errors a user can act on. The CLI prints them as one line, without a traceback."""

from __future__ import annotations


class RdipError(Exception):
    """Base of every error caused by the user's input or by a problem that cannot be solved."""


class ParamsError(RdipError, ValueError):
    """A parameter file or value is invalid; the message names the field."""


class CatalogueError(RdipError, ValueError):
    """A transition catalogue is invalid; the message names the transition and field."""


class OutputError(RdipError):
    """An output location rdip must not write to, or a folder whose files are not what rdip
    wrote (missing, changed, unexpected)."""


class Terminated(BaseException):
    """The process was asked to stop (SIGTERM, SIGHUP): unwinds like Ctrl-C, so that what was
    being written is removed on the way out (rdip.cli.main installs the handler)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class ChoiceError(RdipError, ValueError):
    """A name that is not one of the choices (a profile, a transcription, a format...)."""


def choose(table: dict, name: str, what: str):
    """`table[name]`, or a ChoiceError naming `what` and the choices."""
    try:
        return table[name]
    except KeyError:
        raise ChoiceError(f"unknown {what} {name!r} (expected one of {', '.join(table)})") from None
