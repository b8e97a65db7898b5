"""What every ``tsigl`` command shares: the typer apps, the one-line user error, the checks of options,
the results folder of commands that loop over objects, and ``--set``/``--hand`` parsing."""

from __future__ import annotations

import contextlib

import typer

from tsigl import jsonio

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Theoretically stable in-grasp learning.")
bench_app = typer.Typer(no_args_is_help=True, help="Speed measurements, reported as ratios to a baseline.")
app.add_typer(bench_app, name="bench")


class UserError(Exception):
    """An error caused by the user's input; printed as one line."""


#: top-level module -> the extra of tsigl that installs it (pyproject.toml), named when a command needs it
EXTRAS: dict[str, str] = {
    "mujoco": "sim", "gymnasium": "sim", "gymnasium_robotics": "sim",
    "torch": "rl", "rsl_rl": "rl", "tensordict": "rl", "tensorboard": "rl", "tqdm": "rl",
    "matplotlib": "viz", "imageio": "viz", "imageio_ffmpeg": "viz", "ray": "cluster",
}


@contextlib.contextmanager
def interruptible(show=None):
    """A Ctrl-C or SIGTERM in training (which checkpoints first and says where) ends the command with one
    line and exit code 130, as a shell does, instead of click's bare "Aborted!". A command that kept its
    finished objects (:class:`tsigl.runfolder.Interrupted`) says where, and ``show`` prints what finished."""
    try:
        yield
    except KeyboardInterrupt as e:
        partial = getattr(e, "result", None)
        if show is not None and partial is not None:
            show(partial)
        typer.echo(f"interrupted{': ' + str(e) if str(e) else ''}", err=True)
        raise typer.Exit(130) from None


def results_out(command: str, out: str, resume: bool) -> str:
    """The results folder of a command that loops over objects: ``--out``, else a new
    ``results/COMMAND-TIME`` (made only once every object has been checked)."""
    if resume and not out:
        raise UserError("--resume needs --out DIR, the folder of the run to continue")
    from tsigl.runfolder import default_out

    return out or str(default_out(command))


def report_outcome(command: str, res: dict, out: str, show) -> None:
    """Print ``res`` with ``show``; then, where some objects failed, name each on stderr, say where the
    finished ones are kept and exit with code 2; else say where the results are."""
    show(res)
    errors = res.get("errors") or {}
    for key, msg in errors.items():
        typer.echo(f"error: {msg if key in msg else f'{key}: {msg}'}", err=True)
    if errors:
        typer.echo(f"{command}: the finished results are kept in {out}; --out {out} --resume runs the "
                   f"{len(errors)} that failed again", err=True)
        raise typer.Exit(2)
    typer.echo(f"{command}: results in {out}", err=True)


def emit(result: dict, as_json: bool) -> None:
    if as_json:
        typer.echo(jsonio.dumps(result))
    else:
        for k, v in result.items():
            typer.echo(f"{k:>28}: {v}")


def positive(name: str, value: int) -> int:
    if value < 1:
        raise UserError(f"--{name} must be a positive integer, got {value}")
    return value


#: The end of every command's --set help.
SET_HELP = ("KEY is GROUP.NAME or NAME alone, e.g. filter.k_max or k_max; the groups are physics, controller, "
            "filter, goals, noise and reward (tsigl.tasks.config.TaskConfig).")

#: Help of every command's --hand.
HAND_HELP = ("The hand: a shipped hand's name (shadow) or a hand description .json file "
             "(see docs/architecture.md, 'Another hand'); default: the run's, else shadow.")


def task_settings(pairs: list[str], options: tuple[str, ...] = (), hand: str = "") -> dict:
    """``--set KEY=VALUE`` pairs -> TaskConfig overrides; the fields other options or the method own are refused
    (``options``: the fields this command sets through an option of the same name, e.g. ``--threads``). ``hand``
    (``--hand``), where given, is checked and set as the task's hand."""
    from tsigl.overrides import parse_overrides
    from tsigl.tasks.base import METHODS, TaskConfig
    from tsigl.tasks.methods import USER_SETTABLE

    fixed = {"skill": "it is the task's", "method": "use --method", "n_envs": "use --envs",
             "seed": "set by train's --seed; evaluation uses its own",
             "objects": "use --objects"}
    fixed.update({k: f"use --{k.replace('_', '-')}" for k in options})
    fixed.update({k: "the method sets it (--method)" for m in METHODS.values() for k in m if k not in USER_SETTABLE})
    fixed["hand"] = "use --hand"
    out = parse_overrides(TaskConfig, pairs, "task", fixed)
    if hand:
        from tsigl.hand.hands import hand_description

        hand_description(hand)  # an unknown name or a bad file: one line, before anything runs
        out["hand"] = hand
    return out
