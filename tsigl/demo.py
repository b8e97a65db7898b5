"""``make demo``: the main pipeline with defaults that finish in about 10 minutes on 2 cores.

1. Skill 1 on the cuboid (FTODG only): slip force and return after the 4.6 N pulse.
2. Skill 2 (VF reposition) trained with 96 envs for a short budget twice: the paper's TSIGL, and
   ``tsigl-safe``, our filter that holds the grip (friction rows about the sensed contact normals), which
   a newcomer should see beside the paper's method since the paper's one still drops objects here.
3. Both trained policies against fixed-gain FTODG on the four evaluation objects, printed as a table.
4. The learning curves written to ``runs/demo/<method>/learning_curve.png``.

The budget is far below the paper's (~40k steps); the table says what these short runs reach.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer

from tsigl import jsonio

DEMO_STEPS = 1200  # control steps per env (60 s of simulated time per env at 20 Hz)
DEMO_ENVS = 96
EVAL_ENVS = 32
EVAL_MAX_STEPS = 160
#: the paper's method and ours that holds the grip, trained alike
METHODS = ("tsigl", "tsigl-safe")
LABELS = {"tsigl": "TSIGL", "tsigl-safe": "TSIGL-safe"}


def set_aside(run_dir: Path) -> Path:
    """Rename ``run_dir`` to a free ``<name>-old-N`` beside it and return the new path."""
    n = 1
    while (aside := run_dir.with_name(f"{run_dir.name}-old-{n}")).exists():
        n += 1
    run_dir.rename(aside)
    return aside


def run_demo(out: str = "runs/demo", steps: int = DEMO_STEPS, envs: int = DEMO_ENVS) -> dict:
    from tsigl.experiments.grasp_test import GraspTestConfig, pulse_test, ramp_test
    from tsigl.rl.evaluate import evaluate
    from tsigl.rl.train import OtherTaskError, train
    from tsigl.viz.plots import plot_learning_curve

    t0 = time.time()
    typer.echo("tsigl demo: FTODG + CBF-filtered gains + PPO on a torque-controlled Shadow Hand (MuJoCo)\n")
    typer.echo("[1/3] Skill 1, cuboid, FTODG only (tsigl grasp-test --object cuboid)")
    cfg = GraspTestConfig()
    ramp, pulse = ramp_test("cuboid", cfg), pulse_test("cuboid", cfg)
    typer.echo(f"      slip force (worst of 6 directions): {ramp['max_force_n']} N   (paper: held up to 8.6 N)")
    typer.echo(f"      4.6 N pulse: peak {pulse['peak_displacement_mm']} mm, return error {pulse['return_error_mm']} mm")

    runs = {}
    for k, method in enumerate(METHODS):
        run_dir = Path(out) / method
        typer.echo(f"\n[2/3] Training {LABELS[method]} on skill2-reposition ({k + 1}/{len(METHODS)}): {envs} envs x "
                   f"{steps} steps (tsigl train --task skill2-reposition --method {method} --envs {envs} "
                   f"--steps {steps} --out {run_dir} --resume)")
        kw = dict(task="skill2-reposition", method=method, envs=envs, steps=steps, seed=0, out=run_dir, resume=True)
        try:
            res = train(**kw)
        except OtherTaskError:  # a demo run of an earlier version: kept aside, and the demo trains afresh
            typer.echo(f"      {run_dir} was trained on another task; moved to {set_aside(run_dir)}")
            res = train(**kw)
        curve = run_dir / "learning_curve.png"
        plot_learning_curve(run_dir / "metrics.jsonl", curve)
        typer.echo(f"      final success EMA {res.get('consecutive_successes_ema', 0):.2f}, drops in training "
                   f"{res.get('drops_total', 0)}, {res.get('steps_per_s', 0):.0f} env-steps/s; curve: {curve}")
        runs[method] = res

    typer.echo(f"\n[3/3] Evaluation on the evaluation objects ({EVAL_ENVS} envs, <= {EVAL_MAX_STEPS} control steps each; "
               "successes per episode / drops)")
    table = {"ftodg": evaluate(None, policy="ftodg", task="skill2-reposition", objects="eval", envs=EVAL_ENVS,
                               max_steps=EVAL_MAX_STEPS)["objects"]}
    for method in METHODS:
        table[method] = evaluate(Path(out) / method, policy="trained", task="skill2-reposition", objects="eval",
                                 envs=EVAL_ENVS, max_steps=EVAL_MAX_STEPS)["objects"]
    cols = ["ftodg", *METHODS]
    typer.echo(f"      {'object':<18}" + "".join(f"{LABELS.get(c, 'FTODG'):>16}" for c in cols))
    for obj in table["ftodg"]:
        cells = [f"{table[c][obj]['mean_consecutive_successes']:.2f} / {table[c][obj]['drops']}" for c in cols]
        typer.echo(f"      {obj:<18}" + "".join(f"{c:>16}" for c in cells))
    typer.echo("      (paper, after ~40k steps: FTODG 20.3/18.0/18.1/14.3, TSIGL 48.3/41.5/43.4/36.5 successes, "
               "no drops)")
    summary = {"skill1": {"max_force_n": ramp["max_force_n"], "return_error_mm": pulse["return_error_mm"]},
               "train": runs, "eval": table, "wall_s": round(time.time() - t0, 1)}
    (Path(out) / "demo_summary.json").write_text(jsonio.dumps(summary, indent=2))
    typer.echo(f"\ndone in {summary['wall_s']:.0f} s; summary in {out}/demo_summary.json")
    return summary
