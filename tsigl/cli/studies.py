"""The commands over whole studies and tasks: experiments and their archives, the report, the claims table,
the goal statistics, the workspace measurement and the demo."""

from __future__ import annotations

import sys

import typer

from tsigl import jsonio
from tsigl.cli.common import HAND_HELP, SET_HELP, UserError, app, emit, interruptible, positive, task_settings


def _experiment_names() -> str:
    """The catalog's experiments, for the help (the catalog imports nothing heavy)."""
    from tsigl.experiments.catalog import EXPERIMENTS

    *head, last = EXPERIMENTS
    return ", ".join(head) + f" or {last}."


@app.command("experiment")
def experiment_cmd(
    name: str = typer.Argument(..., help=_experiment_names()),
    seeds: str = typer.Option(None, help="Training seeds, comma-separated (default 1,2)."),
    steps: int = typer.Option(None, help="Control steps per env of every training run (default: the paper's "
                                         "budget, 40000 for skill 2 and 25000 for skill 3)."),
    envs: int = typer.Option(None, help="Parallel environments per training run (default 96)."),
    out: str = typer.Option("", help="Experiment folder (default results/NAME)."),
    methods: str = typer.Option("", help="Restrict a method comparison to these methods, comma-separated; deploy: "
                                "the one method whose learnt and fixed gains it compares (default tsigl)."),
    objects: str = typer.Option("all", help="grasp-force: object names, 'train', 'eval' or 'all'."),
    runs: str = typer.Option("", help="deploy / step-response: reuse trained runs, e.g. skill2=PATH,skill3=PATH."),
    eval_envs: int = typer.Option(None, help="Environments per object in evaluations (default: --envs)."),
    eval_max_steps: int = typer.Option(None, help="Cap on control steps per object in evaluations (default: none)."),
    search_levels: int = typer.Option(9, help="deploy: levels of the best-fixed grid, gains 0 … K_max."),
    search_envs: int = typer.Option(16, help="deploy: envs per training object in each best-fixed level."),
    search_max_steps: int = typer.Option(400, help="deploy: control steps per training object in each best-fixed "
                                         "level."),
    threads: int = typer.Option(None, help="Simulator threads (default: every core; with --parallel, the cores "
                                "shared among the runs)."),
    parallel: int = typer.Option(None, help="Training runs side by side on this machine, each in a process of its "
                                 "own (default: one after another; with --calibrate, the measured best of `tsigl "
                                 "bench layouts`)."),
    calibrate: bool = typer.Option(False, help="Time a short training run per task before estimating the time; "
                                   "without --threads and --parallel, also choose how many runs go side by side."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the plan and the expected time; run nothing."),
    progress: bool = typer.Option(True, help="Show progress bars."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting in every run and evaluation, "
                                   "KEY=VALUE, repeatable; " + SET_HELP),
    cluster: str = typer.Option("", help="'ray': every training run and evaluation is a Ray task reserving "
                                "--threads CPUs (default 1; with --calibrate on a local Ray, the measured best of "
                                "`tsigl bench layouts`); see docs/cluster.md."),
    address: str = typer.Option("", help="--cluster ray: the cluster's address (default: RAY_ADDRESS, then a cluster "
                                "started on this machine, else a new local one)."),
) -> None:
    """Run one of the paper's experiments into results/NAME (resumable: finished runs are skipped)."""
    if cluster not in ("", "ray"):
        raise UserError(f"unknown --cluster {cluster!r}; valid: ray")
    if address and not cluster:
        raise UserError("--address needs --cluster ray")
    if parallel is not None and cluster:
        raise UserError("--parallel runs on this machine; on a Ray cluster every run is a task of its own")
    from tsigl.experiments import runner

    exp = runner.EXPERIMENTS.get(name)
    if any(o.strip().lower().endswith(".json") for o in objects.split(",")):
        # its results are filed under each object's identifier, which for a file is a path
        raise UserError("tsigl experiment takes catalog objects only; run an object file with tsigl grasp-test, "
                        "stress or eval")
    if exp is not None and exp.kind == "grasp":
        given = [f"--{k}" for k, v in (("seeds", seeds), ("steps", steps), ("envs", envs)) if v is not None]
        if given:
            typer.echo(f"note: grasp-force trains nothing; {', '.join(given)} ignored", err=True)
        seeds = steps = envs = None
    kw = {"seeds": runner.parse_seeds(seeds)} if seeds is not None else {}
    if envs is not None:
        kw["envs"] = envs
    cfg = runner.ExperimentConfig(
        name, steps=steps, out=out or None, methods=tuple(m.strip() for m in methods.split(",")) if methods else None,
        objects=objects, runs=runner.parse_runs(runs) if runs else (), eval_envs=eval_envs,
        eval_max_steps=eval_max_steps, threads=threads, parallel=parallel, calibrate=calibrate, progress=progress,
        search_levels=search_levels, search_envs=search_envs, search_max_steps=search_max_steps,
        task_overrides=tuple(task_settings(set_, options=("threads",), hand=hand).items()), **kw)
    if dry_run:
        cfg = runner.local_layout(cfg, runner.plan(cfg), typer.echo) if not cluster else cfg
        p = runner.plan(cfg)
        typer.echo(runner.describe(p, runner.estimate(p, runner.calibrate(p, typer.echo) if calibrate else None)))
        return
    with interruptible():
        if cluster:
            from tsigl.experiments.cluster import run_experiment_on_ray

            res = run_experiment_on_ray(cfg, address=address or None, argv=["tsigl", *sys.argv[1:]], log=typer.echo)
        else:
            res = runner.run_experiment(cfg, argv=["tsigl", *sys.argv[1:]], log=typer.echo)
    typer.echo(jsonio.dumps({"out": str(cfg.out_dir), "trained": res["trained"], "skipped": res["skipped"],
                           "wall_s": res["wall_s"]}))


@app.command("archive")
def archive_cmd(
    src: str = typer.Argument(..., help="Experiment folder written by `tsigl experiment` (results/NAME), or "
                              "a finished training run folder (`tsigl train --out RUN`)."),
    out: str = typer.Option(..., help="Folder for the compact copy (must not exist unless --replace)."),
    replace: bool = typer.Option(False, "--replace", help="Replace an earlier archive of the same experiment "
                                 "(refused if it holds a run that SRC lacks or has not got as far)."),
    partial: bool = typer.Option(False, "--partial", help="Keep unfinished runs too, each with its newest "
                                 "checkpoint whole (~13 MB), so that the experiment can resume from the copy."),
    curves: bool = typer.Option(False, "--curves", help="Keep unfinished runs too, each with its settings and "
                                "learning curve only (config.json, metrics.jsonl): small, but they cannot resume."),
) -> None:
    """Copy an experiment folder without TensorBoard files or intermediate checkpoints, each finished run's
    final checkpoint reduced to its policy: small enough to keep, still read by report, eval and experiment.
    A single training run folder is copied the same way (its files, evaluations and policy)."""
    from tsigl.experiments.archive import archive

    typer.echo(jsonio.dumps(archive(src, out, replace=replace, partial=partial, curves=curves)))


@app.command("report")
def report_cmd(
    results: str = typer.Option("results", help="Folder of experiment folders (written by `tsigl experiment`)."),
    out: str = typer.Option("report", help="Output folder: index.html, README.md and figures/."),
) -> None:
    """Write report/index.html and report/README.md: every experiment's tables and figures beside the paper's."""
    from tsigl.experiments.report import build_report

    typer.echo(jsonio.dumps(build_report(results, out)))


@app.command("claims")
def claims_cmd(
    results: str = typer.Option("reference-results", help="Folder of experiment folders and evals/ to judge."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON list, a row per claim."),
    markdown: bool = typer.Option(False, "--markdown", help="Print the claims as a markdown table."),
    style: str = typer.Option("full", help="--markdown: the table's columns: summary (claim, figure, verdict: "
                              "the README's), full (with the paper's figure and ours) or commands (full, with "
                              "the commands that made each figure)."),
    write: list[str] = typer.Option([], help="Rewrite the tables between <!-- NAME:begin/end --> markers in this "
                                    "file (NAME: claims-summary, claims or claims-commands, each in its style), "
                                    "repeatable (README.md, docs/...)."),
) -> None:
    """The paper's claims, and ours, each with the paper's figure, ours from RESULTS and whether it is reproduced."""
    from tsigl.experiments.claims import STYLES, claims, render_markdown, verdict_text, write_tables

    if as_json and markdown:
        raise UserError("give --json or --markdown, not both")
    if style not in STYLES:
        raise UserError(f"unknown --style {style!r}; choose from {', '.join(STYLES)}")
    rows = claims(results)
    for path in write:
        typer.echo(f"{path}: {', '.join(write_tables(path, rows))} table(s) rewritten", err=True)
    if write and not (as_json or markdown):
        return
    if as_json:
        typer.echo(jsonio.dumps([r.as_dict() for r in rows]))
    elif markdown:
        typer.echo(render_markdown(rows, style), nl=False)
    else:
        for r in rows:
            typer.echo(f"{verdict_text(r.reproduced):>8}  {r.claim} ({r.figure})\n"
                       f"{'':>10}paper: {r.paper}\n{'':>10}ours:  {r.ours}")


@app.command("goals")
def goals_cmd(
    task: str = typer.Option("skill2-reposition", help="Task name (see tsigl.tasks.registry)."),
    draws: int = typer.Option(100_000, help="Goals to sample (whole episodes of max_successes goals each)."),
    seed: int = typer.Option(0, help="Seed of the draws."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting, KEY=VALUE, repeatable (e.g. --set "
                                   "goals.goal_pos_range=0.008,0.008,0.004); " + SET_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """How much motion the task's goals ask for, drawn from its goal sampler without physics.
    The median distance between consecutive goals (m or rad), delta, and the shares of goals within delta when drawn."""
    from tsigl.tasks.goal_stats import goal_statistics
    from tsigl.tasks.registry import task_config

    positive("draws", draws)
    emit(goal_statistics(task_config(task, **task_settings(set_, hand=hand)), draws=draws, seed=seed), as_json)


@app.command("workspace")
def workspace_cmd(
    task: str = typer.Option("skill2-reposition", help="Task name: skill 2 moves the VF along the axes, skill 3 "
                             "turns the object about them."),
    objects: str = typer.Option("train", help="Objects: names, 'train', 'eval', 'all' or object .json files, "
                                "comma-separated."),
    method: str = typer.Option("tsigl", help="Method whose filter the fixed gains go through."),
    action: float = typer.Option(1.0, help="The fixed action in [-1, 1] (1: K_max, 0: mid-range gains)."),
    directions: str = typer.Option(",".join(("+x", "-x", "+y", "-y", "+z", "-z")),
                                   help="Signed world axes to ramp the goal along, comma-separated."),
    speed: float = typer.Option(0.0, help="Ramp rate, m/s or rad/s (0: 0.004 m/s, 0.1 rad/s)."),
    distance: float = typer.Option(0.0, help="Ramp end, m or rad (0: 0.03 m, 0.6 rad)."),
    lag: float = typer.Option(0.0, help="Error at which the motion counts as stopped, m or rad (0: the task's delta)."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting, KEY=VALUE, repeatable (default here: "
                                   "no randomization, noise or latency); " + SET_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (per grasp and direction: reach, goal "
                                 "and error at the stop, joints at a limit, tip drift)."),
    progress: bool = typer.Option(True, help="Show a progress bar per object (stderr)."),
) -> None:
    """How far fixed-gain FTODG moves the VF (mm) or turns the object (rad) from each cached grasp.
    Slowly ramped goals along each signed axis: the reach and what stops it (joint limit, contact, slip, drop,
    the filter, stall)."""
    from tsigl.experiments.workspace import markdown, workspace

    for name, v in (("speed", speed), ("distance", distance), ("lag", lag)):
        if v < 0:
            raise UserError(f"--{name} must be >= 0, got {v}")
    if any(p.partition("=")[0].strip() == "n_envs" for p in set_):
        raise UserError("task setting 'n_envs' cannot be set here: the envs are one per cached grasp and direction")
    res = workspace(task, objects=objects, method=method, action=action, directions=directions, speed=speed or None,
                    distance=distance or None, lag=lag or None, progress=progress, **task_settings(set_, hand=hand))
    typer.echo(jsonio.dumps(res) if as_json else markdown(res), nl=as_json)


@app.command("demo")
def demo() -> None:
    """The main job with sensible defaults: what the project can do so far, printed as a short report."""
    from tsigl.demo import run_demo

    run_demo()
