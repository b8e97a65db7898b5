"""``make demo``: the most complete pipeline the project has, with defaults that finish on 2 cores."""

from __future__ import annotations

import typer


def run_demo() -> None:
    from tsigl.bench import physics

    typer.echo("tsigl demo: batched torque-controlled Shadow Hands (MuJoCo)")
    res = physics.run(n_envs=96, nstep=100, repeats=2)
    typer.echo(f"  {res['envs']} envs, {res['threads']} threads, scene: {res['scene']}")
    typer.echo(f"  mujoco.rollout: {res['rollout_sps']:.0f} steps/s   tsigl BatchSim: {res['batchsim_sps']:.0f} "
               f"steps/s   ratio {res['ratio']:.2f} (target >= 0.8)")
