"""Errors a user can act on. The CLI prints them as one line, without a traceback."""

from __future__ import annotations


class RdipError(Exception):
    """Base of every error caused by the user's input or by a problem that cannot be solved."""


class ParamsError(RdipError, ValueError):
    """A parameter file or value is invalid; the message names the field."""


class CatalogueError(RdipError, ValueError):
    """A transition catalogue is invalid; the message names the transition and field."""
