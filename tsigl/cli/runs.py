"""The commands that run the hand: skill 1's grasp test, training, evaluation, the stress test, the fixed-gain
searches and rendering."""

from __future__ import annotations

import typer

from tsigl import jsonio
from tsigl.cli.common import (HAND_HELP, SET_HELP, UserError, app, emit, interruptible, positive, report_outcome,
                              results_out, task_settings)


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

    positive("envs", envs), positive("steps", steps)
    if update_threads < 0:
        raise UserError(f"--update-threads must be >= 0 (0: the simulator's threads), got {update_threads}")
    ppo_cfg = ppo_overrides(ppo, method) if ppo else None
    settings = task_settings(set_, hand=hand)
    if objects:  # resolved: the run's config.json keeps an object file's absolute path
        from tsigl.tasks.preflight import check_objects

        # every object's grasps (and screen) ready before the first iteration, every failure named at once
        settings["objects"] = check_objects(task, objects, method=method, progress=True, **settings)
    with interruptible():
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
    positive("envs", envs)
    out = results_out("eval", out, resume)

    def show(r):
        emit(r, as_json) if as_json else typer.echo(jsonio.dumps(r, indent=2))

    with interruptible(show):
        res = evaluate(run or None, policy=policy, task=task or None, objects=objects, envs=envs,
                       max_steps=max_steps or None, ftodg_action=ftodg_action, checkpoint=checkpoint or None,
                       stochastic=stochastic, method=method or None, progress=progress, out=out, resume=resume,
                       **task_settings(set_, hand=hand))
    report_outcome("eval", res, out, show)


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

    positive("envs", envs), positive("steps", steps)
    if threads < 0:
        raise UserError(f"--threads must be >= 0, got {threads}")
    out = results_out("stress", out, resume)

    def show(r):
        emit(r, as_json) if as_json else typer.echo(jsonio.dumps(r, indent=2))

    with interruptible(show):
        res = stress(task, method=method, policy=policy, objects=objects, envs=envs, steps=steps, seed=seed,
                     threads=threads or None, out=out, forensics=forensics, counterfactual=counterfactual,
                     progress=progress, resume=resume, **task_settings(set_, options=("threads",), hand=hand))
    report_outcome("stress", res, out, show)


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

    positive("envs", envs), positive("max-steps", max_steps)
    kw = task_settings(set_, hand=hand)
    if objects:
        kw["objects"] = objects  # checked, every file and grasp, before the first level runs
    out = results_out("best-fixed", out, resume)

    def show(r):
        if as_json:
            typer.echo(jsonio.dumps(r))
        else:  # a search with failed evaluations has no best level, hence no table
            typer.echo(markdown(r), nl=False) if "table" in r else typer.echo(jsonio.dumps(r, indent=2))

    with interruptible(show):
        res = search(task, method=method, n_levels=levels, envs=envs, max_steps=max_steps, seed=seed,
                     progress=progress, out=out, resume=resume, **kw)
    report_outcome("best-fixed", res, out, show)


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
        positive(name, v)
    if levels < 2 or verdict_seeds < 2:
        raise UserError(f"--levels and --verdict-seeds must be at least 2, got {levels} and {verdict_seeds}")
    if elites > population:
        raise UserError(f"--elites ({elites}) cannot exceed --population ({population})")
    kw = task_settings(set_, hand=hand)
    out = results_out("gain-search", out, resume)

    def show(r):
        if as_json:
            typer.echo(jsonio.dumps(r))
        else:  # a study stopped by a failed evaluation has no verdict
            typer.echo(markdown(r), nl=False) if "verdicts" in r else typer.echo(jsonio.dumps(r, indent=2))

    with interruptible(show):
        res = study(task, method=method, envs=envs, max_steps=max_steps, seed=seed, levels=levels,
                    population=population, generations=generations, elites=elites, verdict_seeds=verdict_seeds,
                    verdict_envs=verdict_envs, out=out, resume=resume, progress=progress, **kw)
    report_outcome("gain-search", res, out, show)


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
                 **task_settings([], hand=hand))
    typer.echo(jsonio.dumps(res))
