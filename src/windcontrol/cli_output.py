"""The output of the ``windcontrol`` command line, shared by cli.py and the command modules beside it (the CLI
layer): the rich consoles on stdout and stderr, and one-line JSON."""

from __future__ import annotations

import json
import sys

from rich.console import Console

__all__ = ["console", "err_console", "print_json"]

console = Console()
err_console = Console(stderr=True)


def print_json(obj: object) -> None:
    """Write ``obj`` as one line of JSON on stdout (numbers that JSON lacks, such as numpy floats, as floats)."""
    sys.stdout.write(json.dumps(obj, indent=None, default=float) + "\n")
