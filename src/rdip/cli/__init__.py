"""The `rdip` command line: one module per command group, each registering its subcommands."""

from rdip.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
