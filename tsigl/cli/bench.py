"""``tsigl bench``: speed measurements, each reported as a ratio to a baseline measured in the same run."""

from __future__ import annotations

import typer

from tsigl import jsonio
from tsigl.cli.common import UserError, bench_app, emit, positive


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
        positive("envs", envs), positive("steps", steps), positive("repeats", repeats)
        emit(bench.run(n_envs=envs, nstep=steps, threads=threads or None, repeats=repeats), as_json)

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

    positive("envs", envs), positive("iterations", iterations)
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

    positive("envs", envs), positive("iterations", iterations)
    if cores < 0:
        raise UserError(f"--cores must be >= 0, got {cores}")
    emit(bench.layouts(task=task, envs=envs, iterations=iterations, cores=cores or None), as_json)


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
