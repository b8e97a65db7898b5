"""The ``tsigl`` command: benchmarks, experiments, training and evaluation as subcommands.

User mistakes (bad names, shapes, values, missing files) raise ``ValueError``/``FileNotFoundError``
deep inside; :func:`main` turns them into one line on stderr and exit code 2, with no traceback (one line
per object where several objects cannot run).

The commands that loop over objects (``stress``, ``eval``, ``best-fixed``) keep each object's result in a
results folder as it finishes (``--out``, else a new ``results/COMMAND-TIME``; :mod:`tsigl.runfolder`), say
where after an error or a Ctrl-C, and take ``--resume``.

The commands live by kind in :mod:`tsigl.cli.runs` (training, evaluation, stress, searches) and
:mod:`tsigl.cli.studies` (experiments, results, tasks), the ``bench`` group in :mod:`tsigl.cli.bench`;
:mod:`tsigl.cli.common` holds what they share.
"""

from __future__ import annotations

import os
import sys

import typer

# importing the command modules registers their commands on the apps, in the order of the help
from tsigl.cli import bench, runs, studies  # noqa: F401
from tsigl.cli.common import EXTRAS, UserError, app, bench_app

__all__ = ["UserError", "app", "bench_app", "main"]


def main() -> None:
    # headless rendering by default (offscreen EGL; MuJoCo reads this when it is first imported); set here,
    # not at import, so that importing tsigl.cli changes nothing in the caller's process
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        app()
    except (UserError, ValueError, FileNotFoundError, FileExistsError, KeyError) as e:
        msg = e.args[0] if e.args else str(e)
        for line in str(msg).splitlines() or [""]:  # several objects that cannot run: a line each
            typer.echo(f"error: {line}", err=True)
        sys.exit(2)
    except ModuleNotFoundError as e:  # a command of an extra that is not installed
        extra = EXTRAS.get((e.name or "").split(".")[0])
        if extra is None:
            raise
        typer.echo(f"error: this command needs {e.name}, from tsigl's '{extra}' extra: "
                   f"pip install 'tsigl[{extra}]'", err=True)
        sys.exit(2)


