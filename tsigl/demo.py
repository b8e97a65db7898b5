"""``make demo``: the main pipeline with defaults that finish in about 10 minutes on 2 cores.

1. Skill 1 on the cuboid (FTODG only): slip force and return after the 4.6 N pulse.
2. TSIGL trained on Skill 2 (VF reposition) with 96 envs for a short budget.
3. The trained policy against fixed-gain FTODG on the four evaluation objects, printed as a table.
4. The learning curve written to ``runs/demo/learning_curve.png``.

The budget is far below the paper's (~40k steps); the table says what this short run reaches.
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


def run_demo(out: str = "runs/demo", steps: int = DEMO_STEPS, envs: int = DEMO_ENVS) -> dict:
    from tsigl.experiments.grasp_test import GraspTestConfig, pulse_test, ramp_test
    from tsigl.rl.evaluate import evaluate
    from tsigl.rl.train import train
    from tsigl.viz.plots import plot_learning_curve

    t0 = time.time()
    typer.echo("tsigl demo: FTODG + CBF-filtered gains + PPO on a torque-controlled Shadow Hand (MuJoCo)\n")
    typer.echo("[1/3] Skill 1, cuboid, FTODG only (tsigl grasp-test --object cuboid)")
    cfg = GraspTestConfig()
    ramp, pulse = ramp_test("cuboid", cfg), pulse_test("cuboid", cfg)
    typer.echo(f"      slip force (worst of 6 directions): {ramp['max_force_n']} N   (paper: held up to 8.6 N)")
    typer.echo(f"      4.6 N pulse: peak {pulse['peak_displacement_mm']} mm, return error {pulse['return_error_mm']} mm")

    typer.echo(f"\n[2/3] Training TSIGL on skill2-reposition: {envs} envs x {steps} steps "
               f"(tsigl train --task skill2-reposition --envs {envs} --steps {steps} --out {out} --resume)")
    res = train(task="skill2-reposition", method="tsigl", envs=envs, steps=steps, seed=0, out=out, resume=True)
    curve = Path(out) / "learning_curve.png"
    plot_learning_curve(Path(out) / "metrics.jsonl", curve)
    typer.echo(f"      final success EMA {res.get('consecutive_successes_ema', 0):.2f}, drops {res.get('drops_total', 0)}, "
               f"{res.get('steps_per_s', 0):.0f} env-steps/s; curve: {curve}")

    typer.echo(f"\n[3/3] Evaluation on the evaluation objects ({EVAL_ENVS} envs, <= {EVAL_MAX_STEPS} control steps each)")
    table = {}
    for policy, run_dir in (("ftodg", None), ("trained", out)):
        table[policy] = evaluate(run_dir, policy=policy, task="skill2-reposition", objects="eval", envs=EVAL_ENVS,
                                 max_steps=EVAL_MAX_STEPS)["objects"]
    typer.echo(f"      {'object':<18}{'FTODG succ':>12}{'TSIGL succ':>12}{'FTODG drops':>13}{'TSIGL drops':>13}")
    for obj in table["ftodg"]:
        f, t = table["ftodg"][obj], table["trained"][obj]
        fs, ts = f["mean_consecutive_successes"], t["mean_consecutive_successes"]
        typer.echo(f"      {obj:<18}{fs:>12.2f}{ts:>12.2f}{f['drops']:>13}{t['drops']:>13}")
    typer.echo("      (paper, after ~40k steps: FTODG 20.3/18.0/18.1/14.3, TSIGL 48.3/41.5/43.4/36.5)")
    summary = {"skill1": {"max_force_n": ramp["max_force_n"], "return_error_mm": pulse["return_error_mm"]},
               "train": res, "eval": table, "wall_s": round(time.time() - t0, 1)}
    (Path(out) / "demo_summary.json").write_text(jsonio.dumps(summary, indent=2))
    typer.echo(f"\ndone in {summary['wall_s']:.0f} s; summary in {out}/demo_summary.json")
    return summary
