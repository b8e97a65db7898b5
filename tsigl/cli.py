"""The ``tsigl`` command: benchmarks, experiments, training and evaluation as subcommands.

User mistakes (bad names, shapes, values, missing files) raise ``ValueError``/``FileNotFoundError``
deep inside; :func:`main` turns them into one line on stderr and exit code 2, with no traceback (one line
per object where several objects cannot run).

The commands that loop over objects (``stress``, ``eval``, ``best-fixed``) keep each object's result in a
results folder as it finishes (``--out``, else a new ``results/COMMAND-TIME``; :mod:`tsigl.runfolder`), say
where after an error or a Ctrl-C, and take ``--resume``.
"""

from __future__ import annotations

import contextlib
import os
import sys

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
def _interruptible(show=None):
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


def _results_out(command: str, out: str, resume: bool) -> str:
    """The results folder of a command that loops over objects: ``--out``, else a new
    ``results/COMMAND-TIME`` (made only once every object has been checked)."""
    if resume and not out:
        raise UserError("--resume needs --out DIR, the folder of the run to continue")
    from tsigl.runfolder import default_out

    return out or str(default_out(command))


def _report(command: str, res: dict, out: str, show) -> None:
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


def _emit(result: dict, as_json: bool) -> None:
    if as_json:
        typer.echo(jsonio.dumps(result))
    else:
        for k, v in result.items():
            typer.echo(f"{k:>28}: {v}")


def _positive(name: str, value: int) -> int:
    if value < 1:
        raise UserError(f"--{name} must be a positive integer, got {value}")
    return value


def _sim_bench(module: str, doc: str, steps: tuple[int, str] = (200, "Physics steps per environment per repeat."),
               repeats: int = 5):
    """A ``bench NAME`` command over ``tsigl.bench.NAME.run(n_envs, nstep, threads, repeats)``: the same options
    for every simulator benchmark (physics and control against mujoco.rollout, filters against tsigl)."""
    steps_default, steps_help = steps
    repeats_default = repeats

    def command(
        envs: int = typer.Option(96, help="Number of parallel environments."),
        steps: int = typer.Option(steps_default, help=steps_help),
        threads: int = typer.Option(0, help="Threads (0: all cores)."),
        repeats: int = typer.Option(repeats_default, help="Interleaved repeats; the best of each is reported."),
        as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    ) -> None:
        import importlib

        bench = importlib.import_module(f"tsigl.bench.{module}")
        _positive("envs", envs), _positive("steps", steps), _positive("repeats", repeats)
        _emit(bench.run(n_envs=envs, nstep=steps, threads=threads or None, repeats=repeats), as_json)

    command.__doc__ = doc
    bench_app.command(module)(command)


_sim_bench("physics", "Batched simulator vs mujoco.rollout on the same scene and states (target ratio >= 0.8).")
_sim_bench("control", "Physics with FTODG at every physics step vs mujoco.rollout (target ratio >= 0.6).")
_sim_bench("filters", "Skill-2 control steps under each gain filter (tsigl, tsigl-friction, tsigl-safe, soft1), as "
           "ratios to tsigl.", steps=(10, "Control steps per method per round."), repeats=3)


@bench_app.command("train")
def bench_train(
    task: str = typer.Option("skill2-reposition", help="Task name with RL gains."),
    envs: int = typer.Option(96, help="Parallel environments of each trainer."),
    iterations: int = typer.Option(3, help="Timed PPO iterations per trainer, interleaved (after one warm-up each)."),
    threads: int = typer.Option(0, help="Simulator threads (0: all cores); the update uses them too."),
    seed: int = typer.Option(0, help="Seed of both trainers."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """PPO iterations at the frozen reference settings and at today's defaults, in one process: env-steps/s
    of both, speedup, the collection/update split, and physics inside training vs mujoco.rollout."""
    from tsigl.bench import train as bench

    _positive("envs", envs), _positive("iterations", iterations)
    if threads < 0:
        raise UserError(f"--threads must be >= 0, got {threads}")
    res = bench.run(task=task, envs=envs, iterations=iterations, threads=threads or None, seed=seed)
    typer.echo(jsonio.dumps(res)) if as_json else typer.echo(jsonio.dumps(res, indent=2))


@bench_app.command("layouts")
def bench_layouts(
    task: str = typer.Option("skill2-reposition", help="Task name with RL gains."),
    envs: int = typer.Option(96, help="Parallel environments of each run."),
    iterations: int = typer.Option(3, help="Timed PPO iterations per run (after one warm-up)."),
    cores: int = typer.Option(0, help="Cores to share (0: every core)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Training throughput of each way to share the cores among a grid's runs (k runs side by side, cores/k
    threads each), measured now in separate processes; `best` is what `tsigl experiment --cluster ray
    --calibrate` uses on this machine."""
    from tsigl.bench import train as bench

    _positive("envs", envs), _positive("iterations", iterations)
    if cores < 0:
        raise UserError(f"--cores must be >= 0, got {cores}")
    _emit(bench.layouts(task=task, envs=envs, iterations=iterations, cores=cores or None), as_json)


@bench_app.command("cbf")
def bench_cbf(
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    seed: int = typer.Option(0, help="Seed of the random instances."),
) -> None:
    """Exact batched CBF QP solver vs a per-instance DAQP loop, N in {96, 1024, 4096}, G in {3, 6}."""
    from tsigl.bench import cbf

    res = cbf.run(seed=seed)
    if as_json:
        typer.echo(jsonio.dumps(res))
    else:
        typer.echo(jsonio.dumps(res, indent=2))


@app.command("grasp-test")
def grasp_test(
    object_name: str = typer.Option(..., "--object", help="Object name, 'eval', 'train', 'all' or object .json file."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    plot: str = typer.Option("", help="Write the displacement traces to this PNG."),
    feedforward: bool = typer.Option(False, help="Add our weight feed-forward term (not in the paper)."),
    f_d: float = typer.Option(400.0, help="Stable-grasp stiffness f_d, N/m."),
    joint_stiffness: float = typer.Option(0.4, help="Passive joint springs, N·m/rad."),
    trace: bool = typer.Option(False, help="Include the displacement traces in the JSON."),
) -> None:
    """Skill 1: ramp a force until slip (max_force_n) and apply a 4.6 N pulse (return_error_mm)."""
    from tsigl.experiments import grasp_test as gt

    names = "eval" if object_name == "all" else object_name
    cfg = gt.GraspTestConfig(f_d=f_d, joint_stiffness=joint_stiffness, weight_feedforward=feedforward)
    res = gt.run(names, cfg, plot=plot or None)
    if not trace:
        for v in res.values():
            v.pop("trace", None)
    if len(res) == 1:
        res = next(iter(res.values())) | {"object": next(iter(res))}
    if as_json:
        typer.echo(jsonio.dumps(res))
    else:
        for name, v in (res.items() if "object" not in res else [(res["object"], res)]):
            typer.echo(f"{name}: max_force_n={v['max_force_n']} return_error_mm={v['return_error_mm']} "
                       f"peak_displacement_mm={v['peak_displacement_mm']}")


#: The end of every command's --set help.
SET_HELP = ("KEY is GROUP.NAME or NAME alone, e.g. filter.k_max or k_max; the groups are physics, controller, "
            "filter, goals, noise and reward (tsigl.tasks.config.TaskConfig).")

#: Help of every command's --hand.
HAND_HELP = ("The hand: a shipped hand's name (shadow) or a hand description .json file "
             "(see docs/architecture.md, 'Another hand'); default: the run's, else shadow.")


def _task_settings(pairs: list[str], options: tuple[str, ...] = (), hand: str = "") -> dict:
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


@app.command("train")
def train_cmd(
    task: str = typer.Option("skill2-reposition", help="Task name (see tsigl.tasks.registry)."),
    method: str = typer.Option("tsigl", help="Method: tsigl (CBF filter); tsigl-friction (ours: + friction rows about "
                               "d_i); tsigl-safe (ours: + friction rows about the sensed contact normal, goal "
                               "ramp); soft1, soft2, soft3 (no CBF, force-band penalty; soft2: "
                               "r_drop x3, soft3: gamma 0.995); e2e, e2e-nograv (joint targets, skill 3)."),
    envs: int = typer.Option(96, help="Parallel environments."),
    objects: str = typer.Option("", help="Objects: names, 'train', 'eval', 'all' or object .json files, comma-separated "
                                "(default: the task's); a resume needs the same ones."),
    steps: int = typer.Option(8000, help="Control steps per environment (rounded up to whole rollouts)."),
    seed: int = typer.Option(0, help="Seed."),
    out: str = typer.Option("runs/skill2", help="Run folder (config.json, metrics.jsonl, tb/, checkpoints)."),
    resume: bool = typer.Option(False, help="Continue from the newest checkpoint in --out."),
    ppo: list[str] = typer.Option([], help="Override a PPO setting, KEY=VALUE, repeatable (e.g. --ppo init_std=0.3); "
                                  "defaults: Isaac Lab's Shadow Hand rsl_rl config, see tsigl.rl.train.PPOConfig."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting, KEY=VALUE, repeatable (e.g. --set "
                                   "goals.goal_pos_range=0.008,0.008,0.004); " + SET_HELP),
    update_threads: int = typer.Option(0, help="Torch threads of the PPO update; 0: the simulator's threads "
                                       "(--set threads=N, default every core), back to 1 if another process slows it."),
) -> None:
    """Train a policy with PPO (rsl_rl); checkpoints allow --resume after an interruption."""
    from tsigl.rl.train import ppo_overrides, train

    _positive("envs", envs), _positive("steps", steps)
    if update_threads < 0:
        raise UserError(f"--update-threads must be >= 0 (0: the simulator's threads), got {update_threads}")
    ppo_cfg = ppo_overrides(ppo, method) if ppo else None
    settings = _task_settings(set_, hand=hand)
    if objects:  # resolved: the run's config.json keeps an object file's absolute path
        from tsigl.tasks.preflight import check_objects

        # every object's grasps (and screen) ready before the first iteration, every failure named at once
        settings["objects"] = check_objects(task, objects, method=method, progress=True, **settings)
    with _interruptible():
        res = train(task=task, method=method, envs=envs, steps=steps, seed=seed, out=out, resume=resume, ppo=ppo_cfg,
                    update_threads=update_threads or None, **settings)
    typer.echo(jsonio.dumps(res))


@app.command("eval")
def eval_cmd(
    run: str = typer.Option("", help="Run folder of a trained policy."),
    policy: str = typer.Option("trained", help="'trained' (needs --run) or 'ftodg' (fixed gains)."),
    task: str = typer.Option("", help="Task name (default: the run's task)."),
    objects: str = typer.Option("eval", help="Objects: names, 'eval', 'train' or object .json files, "
                                "comma-separated."),
    envs: int = typer.Option(96, help="Environments per object."),
    max_steps: int = typer.Option(0, help="Cap on control steps per object (0: until every env reset once)."),
    ftodg_action: float = typer.Option(0.0, help="--policy ftodg: the fixed action in [-1, 1] (0: mid-range gains, "
                                       "the paper's baseline; 1: K_max)."),
    checkpoint: str = typer.Option("", help="--run: this model_N.pt instead of the newest."),
    stochastic: bool = typer.Option(False, help="--run: sample actions from the policy's distribution, as in training."),
    method: str = typer.Option("", help="Deploy under this method's filter (default: the run's method, or tsigl), "
                               "e.g. tsigl-friction for a TSIGL policy with the friction rows."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting, KEY=VALUE, repeatable; " + SET_HELP),
    out: str = typer.Option("", help="Results folder: each object's result kept as it finishes, result.json at the "
                            "end (default: a new results/eval-TIME)."),
    resume: bool = typer.Option(False, help="Skip the objects --out already holds (refused if it was made under "
                                "other settings)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    progress: bool = typer.Option(True, help="Show a progress bar of the envs that reached their first reset "
                                  "(stderr)."),
) -> None:
    """Mean consecutive successes at the first reset of each env, per object, drops and per-goal success rate.
    Every object is checked before the first is simulated; each one's result is kept as it finishes."""
    from pathlib import Path

    from tsigl.rl.evaluate import evaluate

    if run and not (Path(run) / "config.json").exists():
        raise FileNotFoundError(f"no trained run at {run!r} (config.json missing)")
    if policy == "ftodg" and run:
        raise UserError("--policy ftodg runs fixed gains; do not pass --run with it")
    _positive("envs", envs)
    out = _results_out("eval", out, resume)

    def show(r):
        _emit(r, as_json) if as_json else typer.echo(jsonio.dumps(r, indent=2))

    with _interruptible(show):
        res = evaluate(run or None, policy=policy, task=task or None, objects=objects, envs=envs,
                       max_steps=max_steps or None, ftodg_action=ftodg_action, checkpoint=checkpoint or None,
                       stochastic=stochastic, method=method or None, progress=progress, out=out, resume=resume,
                       **_task_settings(set_, hand=hand))
    _report("eval", res, out, show)


@app.command("stress")
def stress_cmd(
    task: str = typer.Option("skill2-reposition", help="Task name (see tsigl.tasks.registry)."),
    method: str = typer.Option("tsigl", help="Method whose filter the actions go through (see train --method)."),
    policy: str = typer.Option("kmax", help="random (uniform, redrawn every step), bang-bang (each element jumps "
                               "between -1 and 1 at random times), kmax / mid / zero (constant +1 / 0 / -1), or "
                               "run:PATH (a trained run's deterministic policy), or sample:PATH (its actions sampled "
                               "from its distribution, as in training)."),
    objects: str = typer.Option("eval", help="Objects: names, 'train', 'eval', 'all' or object .json files, "
                                "comma-separated."),
    envs: int = typer.Option(16, help="Environments per object."),
    steps: int = typer.Option(400, help="Control steps per object."),
    seed: int = typer.Option(0, help="Seed of the task and the policy."),
    threads: int = typer.Option(0, help="Simulator threads (0: all cores)."),
    out: str = typer.Option("", help="Results folder: each object's result kept as it finishes, the per-drop evidence "
                            "(drops_OBJECT.jsonl), result.json at the end (default: a new results/stress-TIME)."),
    resume: bool = typer.Option(False, help="Skip the objects --out already holds (refused if it was made under "
                                "other settings)."),
    forensics: bool = typer.Option(True, help="Replay and classify every drop (costs ~1 s per drop)."),
    counterfactual: bool = typer.Option(False, help="Also rerun every drop from its last goal step with the goal held "
                                        "and with it ramped over 0.25 s and 1 s, and count the drops each avoids."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting, KEY=VALUE, repeatable (e.g. "
                                   "physics.physics_dt=0.002); " + SET_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    progress: bool = typer.Option(True, help="Show a progress bar (stderr)."),
) -> None:
    """Any policy through any method's filter, randomization on: drops, goal success rate and drop causes.
    Every object is checked before the first is simulated; each one's result is kept as it finishes."""
    from tsigl.experiments.stress import stress

    _positive("envs", envs), _positive("steps", steps)
    if threads < 0:
        raise UserError(f"--threads must be >= 0, got {threads}")
    out = _results_out("stress", out, resume)

    def show(r):
        _emit(r, as_json) if as_json else typer.echo(jsonio.dumps(r, indent=2))

    with _interruptible(show):
        res = stress(task, method=method, policy=policy, objects=objects, envs=envs, steps=steps, seed=seed,
                     threads=threads or None, out=out, forensics=forensics, counterfactual=counterfactual,
                     progress=progress, resume=resume, **_task_settings(set_, options=("threads",), hand=hand))
    _report("stress", res, out, show)


@app.command("best-fixed")
def best_fixed_cmd(
    task: str = typer.Option("skill2-reposition", help="Task name (see tsigl.tasks.registry)."),
    method: str = typer.Option("tsigl", help="Method whose filter the fixed gains go through."),
    levels: int = typer.Option(9, help="Levels of the grid: uniform gains 0 … K_max, evenly spaced."),
    objects: str = typer.Option("", help="Objects to choose on (default: the task's training objects)."),
    envs: int = typer.Option(16, help="Environments per object and level."),
    max_steps: int = typer.Option(400, help="Control steps per object and level."),
    seed: int = typer.Option(1000, help="Seed of the evaluation tasks."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting, KEY=VALUE, repeatable; " + SET_HELP),
    out: str = typer.Option("", help="Results folder: each level's result on each object kept as it finishes, "
                            "result.json at the end (default: a new results/best-fixed-TIME)."),
    resume: bool = typer.Option(False, help="Skip the evaluations --out already holds (refused if it was made "
                                "under other settings; levels and objects may differ)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    progress: bool = typer.Option(True, help="Show a progress bar over the levels and objects (stderr)."),
) -> None:
    """The best constant gain: a grid of uniform gain levels on the training objects, ranked by goal success.
    Every object is checked before the first level runs; each evaluation is kept as it finishes."""
    from tsigl.experiments.best_fixed import markdown, search

    _positive("envs", envs), _positive("max-steps", max_steps)
    kw = _task_settings(set_, hand=hand)
    if objects:
        kw["objects"] = objects  # checked, every file and grasp, before the first level runs
    out = _results_out("best-fixed", out, resume)

    def show(r):
        if as_json:
            typer.echo(jsonio.dumps(r))
        else:  # a search with failed evaluations has no best level, hence no table
            typer.echo(markdown(r), nl=False) if "table" in r else typer.echo(jsonio.dumps(r, indent=2))

    with _interruptible(show):
        res = search(task, method=method, n_levels=levels, envs=envs, max_steps=max_steps, seed=seed,
                     progress=progress, out=out, resume=resume, **kw)
    _report("best-fixed", res, out, show)


@app.command("gain-search")
def gain_search_cmd(
    task: str = typer.Option("skill2-reposition", help="Task name (see tsigl.tasks.registry)."),
    method: str = typer.Option("tsigl", help="Method whose filter the gains go through."),
    envs: int = typer.Option(8, help="Environments per object in each search evaluation."),
    max_steps: int = typer.Option(400, help="Control steps per object in each evaluation."),
    seed: int = typer.Option(1000, help="Seed of the search evaluations (the verdict uses SEED+1 …)."),
    levels: int = typer.Option(9, help="Levels of the uniform grid, gains 0 … K_max."),
    population: int = typer.Option(10, help="Cross-entropy candidates per generation."),
    generations: int = typer.Option(3, help="Cross-entropy generations per family."),
    elites: int = typer.Option(3, help="Candidates a generation keeps to refit the search."),
    verdict_seeds: int = typer.Option(4, help="Fresh seeds on which the finalists are compared, paired."),
    verdict_envs: int = typer.Option(16, help="Environments per object in each verdict evaluation."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
    set_: list[str] = typer.Option([], "--set", help="Override a task setting, KEY=VALUE, repeatable; " + SET_HELP),
    out: str = typer.Option("", help="Results folder: each evaluation kept as it finishes, result.json at the "
                            "end (default: a new results/gain-search-TIME)."),
    resume: bool = typer.Option(False, help="Skip the evaluations --out already holds."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    progress: bool = typer.Option(True, help="Show a progress bar over the evaluations (stderr)."),
) -> None:
    """Where learning can matter: the best uniform gain, per-finger/per-axis constants and an error-scheduled
    gain policy, searched with no PPO on the training objects, then compared on fresh seeds (≥ 2 SE verdict)."""
    from tsigl.experiments.gain_search import markdown, study

    for name, v in (("envs", envs), ("max-steps", max_steps), ("population", population),
                    ("generations", generations), ("elites", elites), ("verdict-envs", verdict_envs)):
        _positive(name, v)
    if levels < 2 or verdict_seeds < 2:
        raise UserError(f"--levels and --verdict-seeds must be at least 2, got {levels} and {verdict_seeds}")
    if elites > population:
        raise UserError(f"--elites ({elites}) cannot exceed --population ({population})")
    kw = _task_settings(set_, hand=hand)
    out = _results_out("gain-search", out, resume)

    def show(r):
        if as_json:
            typer.echo(jsonio.dumps(r))
        else:  # a study stopped by a failed evaluation has no verdict
            typer.echo(markdown(r), nl=False) if "verdicts" in r else typer.echo(jsonio.dumps(r, indent=2))

    with _interruptible(show):
        res = study(task, method=method, envs=envs, max_steps=max_steps, seed=seed, levels=levels,
                    population=population, generations=generations, elites=elites, verdict_seeds=verdict_seeds,
                    verdict_envs=verdict_envs, out=out, resume=resume, progress=progress, **kw)
    _report("gain-search", res, out, show)


@app.command("render")
def render_cmd(
    out: str = typer.Option(..., help="Output MP4 file."),
    run: str = typer.Option("", help="Run folder of a trained policy."),
    policy: str = typer.Option("", help="'trained' (the default with --run) or 'ftodg' (fixed gains, needs --task)."),
    task: str = typer.Option("", help="Task name (default: the run's task)."),
    object_name: str = typer.Option("tuna_can", "--object", help="One object name or object .json file."),
    seconds: float = typer.Option(10.0, help="Simulated time to render, s."),
    fps: float = typer.Option(30.0, help="Frames per second of simulated time."),
    width: int = typer.Option(640, help="Frame width, pixels (even)."),
    height: int = typer.Option(480, help="Frame height, pixels (even)."),
    forces: bool = typer.Option(False, help="Draw the commanded FTODG fingertip forces as arrows."),
    seed: int = typer.Option(1000, help="Seed of the task (goals, physics randomization, noise)."),
    hand: str = typer.Option("", "--hand", help=HAND_HELP),
) -> None:
    """Render one env of a task, run by a trained policy or fixed FTODG gains, to an MP4 video."""
    from tsigl.viz.render import render

    res = render(out, run=run or None, policy=policy or None, task=task or None, object_name=object_name,
                 seconds=seconds, fps=fps, width=width, height=height, forces=forces, seed=seed,
                 **_task_settings([], hand=hand))
    typer.echo(jsonio.dumps(res))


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
    threads: int = typer.Option(None, help="Simulator threads (default: every core)."),
    calibrate: bool = typer.Option(False, help="Time a short training run per task before estimating the time."),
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
        eval_max_steps=eval_max_steps, threads=threads, calibrate=calibrate, progress=progress,
        search_levels=search_levels, search_envs=search_envs, search_max_steps=search_max_steps,
        task_overrides=tuple(_task_settings(set_, options=("threads",), hand=hand).items()), **kw)
    if dry_run:
        p = runner.plan(cfg)
        typer.echo(runner.describe(p, runner.estimate(p, runner.calibrate(p, typer.echo) if calibrate else None)))
        return
    with _interruptible():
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
) -> None:
    """Copy an experiment folder without TensorBoard files or intermediate checkpoints, each finished run's
    final checkpoint reduced to its policy: small enough to keep, still read by report, eval and experiment.
    A single training run folder is copied the same way (its files, evaluations and policy)."""
    from tsigl.experiments.archive import archive

    typer.echo(jsonio.dumps(archive(src, out, replace=replace, partial=partial)))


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

    _positive("draws", draws)
    _emit(goal_statistics(task_config(task, **_task_settings(set_, hand=hand)), draws=draws, seed=seed), as_json)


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
    Slowly ramped goals along each signed axis: the reach and what stops it (joint limit, contact, slip, drop, stall)."""
    from tsigl.experiments.workspace import markdown, workspace

    for name, v in (("speed", speed), ("distance", distance), ("lag", lag)):
        if v < 0:
            raise UserError(f"--{name} must be >= 0, got {v}")
    if any(p.partition("=")[0].strip() == "n_envs" for p in set_):
        raise UserError("task setting 'n_envs' cannot be set here: the envs are one per cached grasp and direction")
    res = workspace(task, objects=objects, method=method, action=action, directions=directions, speed=speed or None,
                    distance=distance or None, lag=lag or None, progress=progress, **_task_settings(set_, hand=hand))
    typer.echo(jsonio.dumps(res) if as_json else markdown(res), nl=as_json)


@app.command("demo")
def demo() -> None:
    """The main job with sensible defaults: what the project can do so far, printed as a short report."""
    from tsigl.demo import run_demo

    run_demo()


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


if __name__ == "__main__":
    main()
