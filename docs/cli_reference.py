"""Write docs/cli.md from the ``tsigl`` command's own help: ``python docs/cli_reference.py``."""

from __future__ import annotations

import os
from pathlib import Path

import typer
from typer.testing import CliRunner

from tsigl.cli import app

OUT = Path(__file__).resolve().parent / "cli.md"


def main() -> None:
    os.environ.update({"COLUMNS": "110", "NO_COLOR": "1", "TERM": "dumb"})
    runner = CliRunner()
    group = typer.main.get_command(app)
    parts = ["# `tsigl` command reference\n",
             "Generated from the command's own `--help` by `python docs/cli_reference.py`; the main commands,\n"
             "with examples, are in the [README](../README.md#main-commands).\n"]
    names = [[n] for n in group.commands if n != "bench"] + [["bench", n] for n in group.commands["bench"].commands]
    for args in [[]] + sorted(names, key=lambda a: a != ["demo"]):
        text = runner.invoke(app, [*args, "--help"], prog_name="tsigl", terminal_width=110).output
        text = "\n".join(line.rstrip() for line in text.splitlines()).strip("\n")
        parts.append(f"## `tsigl {' '.join(args)}`\n\n```text\n{text.rstrip()}\n```\n" if args else
                     f"```text\n{text.rstrip()}\n```\n")
    OUT.write_text("\n".join(parts))


if __name__ == "__main__":
    main()
