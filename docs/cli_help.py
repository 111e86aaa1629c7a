"""Regenerate docs/cli.md from the command line's own ``--help``: ``python docs/cli_help.py > docs/cli.md``.

tests/test_cli.py checks that the committed file is what this prints.
"""

from __future__ import annotations

import contextlib
import io
import os

os.environ["COLUMNS"] = "110"  # argparse wraps to the terminal: fix the width so the text is reproducible

from wheelnav import cli

HEADER = """# The command line

`wheelnav COMMAND [options]` (or `python -m wheelnav`), one module per command in
`wheelnav/commands/`. A user's mistake (a bad file, an unknown name, a value out of range) prints one
line on stderr and exits with code 2; `-v` / `-vv` give more log output. Every command below is shown
with its own `--help`, regenerated from the code by `python docs/cli_help.py > docs/cli.md`.
"""

BENCHES = ("nmea", "localization", "env", "curbs", "slip")


def help_text(argv: list[str]) -> str:
    """What ``wheelnav ARGV --help`` prints."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
        cli.main([*argv, "--help"])
    return buf.getvalue().rstrip()


def cli_markdown() -> str:
    """docs/cli.md: the overview, then every command's and every benchmark's help."""
    parts = [HEADER, "## Overview\n", "```", help_text([]), "```"]
    for name in cli.COMMANDS:
        parts += [f"\n## `wheelnav {name}`\n", "```", help_text([name]), "```"]
        if name == "bench":
            for sub in BENCHES:
                parts += [f"\n### `wheelnav bench {sub}`\n", "```", help_text(["bench", sub]), "```"]
    return "\n".join(parts) + "\n"


if __name__ == "__main__":
    print(cli_markdown(), end="")
