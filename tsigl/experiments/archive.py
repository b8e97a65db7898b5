"""``tsigl archive SRC --out DST``: a compact copy of an experiment folder, to keep or publish with the code.

A paper-budget run leaves about 15 MB per checkpoint (actor, critic, Adam moments, the env's state) and
one checkpoint per 50 iterations. What a reader needs to check and reuse the results is far smaller; the
copy keeps:

- ``meta.json``, ``summary.json``, ``table.md``, the figures (``*.png``) and ``data/``, unchanged;
- per finished run (its final checkpoint ``model_<iterations-1>.pt`` exists): ``config.json``,
  ``metrics.jsonl``, ``run_summary.json``, and the final checkpoint reduced to the policy
  (:func:`tsigl.rl.train.write_policy_checkpoint`, about 2 MB);
- ``archive.json``: where it came from, when, and per run the checkpoint kept with its policy digest.

Left out: TensorBoard files, intermediate checkpoints, and unfinished runs; ``archive.json`` and the
returned summary name what was left out. With ``partial=True`` (``--partial``) an unfinished run is kept
with its newest checkpoint whole (about 13 MB: resuming needs the critic, the optimizer and the env's
state), so the experiment can go on elsewhere, exactly where it stopped. With ``curves=True``
(``--curves``) an unfinished run is kept without any checkpoint: its ``config.json`` and ``metrics.jsonl``
(a few hundred KB), with a ``progress.json`` that marks it, so the copy shows how far each run got and what
it learnt so far; such a run cannot resume, and training refuses to start it again over its curve.

A single training run that no experiment wrote (``tsigl train --out RUN``: a study's run) is archived the
same way by :func:`archive_run` (``tsigl archive RUN --out DST``; :func:`archive` tells the two apart by ``meta.json``):
its run files, its final checkpoint reduced to the policy, its evaluations (``eval*.json``) and
``archive.json``; it must have finished.

The copy is still an experiment folder. ``tsigl report`` reads it; ``tsigl eval --run DST/runs/KEY`` and
``tsigl experiment deploy --runs skill2=DST/runs/KEY`` evaluate its policies; and
``tsigl experiment NAME --out DST`` (or a copy of DST) treats every archived run as finished, so it trains
only the missing runs and rewrites the table with all of them. Evaluations cached in ``data/`` stay valid,
since they are keyed by the policy's weights, which the policy-only checkpoint keeps.
"""

from __future__ import annotations

import datetime as _dt
import json
import shutil
from pathlib import Path
from typing import Any

from tsigl import jsonio
from tsigl.experiments.plan import _existing_iterations

RUN_FILES: tuple[str, ...] = ("config.json", "metrics.jsonl", "run_summary.json")
TOP_FILES: tuple[str, ...] = ("meta.json", "summary.json", "table.md")


def _finished_checkpoint(run: Path) -> Path | None:
    """The final checkpoint of run folder ``run`` if the run finished, else None."""
    cfg = json.loads((run / "config.json").read_text())
    iterations = cfg.get("iterations")
    if not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"{run}/config.json has no valid 'iterations'; is it a tsigl training run?")
    ck = run / f"model_{iterations - 1}.pt"
    return ck if ck.is_file() else None


def _finished_runs(exp: Path) -> tuple[dict[str, Path], list[str]]:
    """``{key: final checkpoint}`` of the finished runs in ``exp/runs``, and the unfinished run folders."""
    finished, unfinished = {}, []
    root = exp / "runs"
    for run in sorted(d for d in root.iterdir() if d.is_dir()) if root.is_dir() else []:
        if not (run / "config.json").is_file():
            continue
        ck = _finished_checkpoint(run)
        if ck is None:
            unfinished.append(run.name)
        else:
            finished[run.name] = ck
    return finished, unfinished


def _copy_run_files(run_src: Path, run_dst: Path) -> None:
    """Copy a run folder's :data:`RUN_FILES` (those it has) into a new folder ``run_dst``; of a run still
    training, ``metrics.jsonl`` up to its last whole line."""
    run_dst.mkdir(parents=True)
    for f in RUN_FILES:
        if (run_src / f).is_file():
            shutil.copy2(run_src / f, run_dst / f)
    metrics = run_dst / "metrics.jsonl"
    if metrics.is_file():
        data = metrics.read_bytes()
        if data and not data.endswith(b"\n"):  # a line being written as it was copied
            metrics.write_bytes(data[:data.rfind(b"\n") + 1])


def _fresh_tmp(dst: Path) -> Path:
    """The staging folder beside ``dst`` (not yet made), cleared of an earlier attempt's leftovers."""
    tmp = dst.with_name(f".{dst.name}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    return tmp


def _publish(tmp: Path, dst: Path, record: dict[str, Any]) -> None:
    """Write ``record`` (with the time of archiving) as ``tmp/archive.json`` and move ``tmp`` to ``dst``."""
    record = {**record, "archived": _dt.datetime.now().astimezone().isoformat(timespec="seconds")}
    (tmp / "archive.json").write_text(jsonio.dumps(record, indent=2) + "\n")
    tmp.replace(dst)


def _folder_bytes(d: Path) -> int:
    return sum(p.stat().st_size for p in d.rglob("*") if p.is_file())


def _experiment_name(d: Path) -> str:
    if not d.is_dir():
        raise FileNotFoundError(f"no experiment folder at {d}")
    if not (d / "meta.json").is_file():
        raise FileNotFoundError(f"{d} is not an experiment folder (no meta.json); `tsigl experiment NAME --out` "
                                "writes one")
    meta = json.loads((d / "meta.json").read_text())
    if "experiment" not in meta:
        raise ValueError(f"{d}/meta.json names no experiment; was it written by `tsigl experiment`?")
    return meta["experiment"]


def _logged(run: Path) -> int:
    """Iterations in run folder ``run``'s ``metrics.jsonl`` (0 without one)."""
    try:
        return sum(1 for ln in (run / "metrics.jsonl").read_text().splitlines() if ln.strip())
    except OSError:
        return 0


def _set_back(key: str, src: Path, dst: Path, partial: bool, curves: bool) -> bool:
    """Whether the new archive would drop or set back unfinished run ``key`` of the old archive ``dst``."""
    old, new = dst / "runs" / key, src / "runs" / key
    if not (partial or curves) or not new.is_dir():
        return True
    if partial:
        return _existing_iterations(new) < _existing_iterations(old)
    # a curve replaces a curve that is no longer, but never a checkpoint that could resume
    return _existing_iterations(old) > 0 or _logged(new) < _logged(old)


def archive_experiment(src: str | Path, dst: str | Path, *, replace: bool = False,
                       partial: bool = False, curves: bool = False) -> dict[str, Any]:
    """Write the compact copy of experiment folder ``src`` to ``dst`` (see the module docstring).

    ``dst`` must not exist unless ``replace``; then it must hold an archive of the same experiment, and
    every run in it must be in ``src`` too, as far along or further, so that replacing it loses nothing.
    ``partial`` keeps unfinished runs with their newest checkpoint whole; ``curves`` keeps them with their
    settings and learning curve only. Returns a summary: the runs kept, the ones left out (and why) and the
    bytes before and after.
    """
    from tsigl.rl.train import CURVE_ONLY, latest_checkpoint, policy_digest, write_policy_checkpoint

    if partial and curves:
        raise ValueError("give --partial (unfinished runs with a checkpoint to resume from) or --curves (their "
                         "learning curves only), not both")
    src, dst = Path(src), Path(dst)
    name = _experiment_name(src)
    if src.resolve() == dst.resolve():
        raise ValueError(f"--out {dst} is the experiment folder itself; archive to another folder")
    finished, unfinished = _finished_runs(src)
    missing = [f for f in TOP_FILES if not (src / f).is_file()]
    if missing and not (partial or curves):
        raise FileNotFoundError(f"{src} has no {', '.join(missing)}: no call of the experiment has finished yet; "
                                "finish it, or pass --partial or --curves to carry its unfinished runs")
    if dst.exists():
        if not replace:
            raise FileExistsError(f"{dst} exists; pass --replace to replace it with a fresh archive of {src}")
        old_name = _experiment_name(dst)
        if old_name != name:
            raise ValueError(f"{dst} holds an archive of {old_name!r}, not {name!r}; use another --out")
        old_finished, old_unfinished = _finished_runs(dst)
        lost = sorted(set(old_finished) - set(finished))
        if lost:
            raise ValueError(f"{dst} holds finished runs that {src} lacks: {', '.join(lost)}; copy them into "
                             f"{src}/runs first (and rerun the experiment command to update its table)")
        behind = sorted(k for k in old_unfinished if k not in finished and _set_back(k, src, dst, partial, curves))
        if behind:
            raise ValueError(f"{dst} holds unfinished runs that this archive would drop or set back: "
                             f"{', '.join(behind)}; pass --partial or --curves as before, or copy them into "
                             f"{src}/runs first")
        shutil.rmtree(dst)

    tmp = _fresh_tmp(dst)
    tmp.mkdir(parents=True)
    for f in TOP_FILES:
        if (src / f).is_file():
            shutil.copy2(src / f, tmp / f)
    for png in sorted(src.glob("*.png")):
        shutil.copy2(png, tmp / png.name)
    if (src / "data").is_dir():
        shutil.copytree(src / "data", tmp / "data")
    runs: dict[str, Any] = {}
    for key, ck in finished.items():
        run_src, run_dst = ck.parent, tmp / "runs" / key
        _copy_run_files(run_src, run_dst)
        kept = write_policy_checkpoint(ck, run_dst / ck.name)
        runs[key] = {"checkpoint": ck.name, "policy_sha256": policy_digest(kept), "source_bytes": _folder_bytes(run_src),
                     "bytes": sum(p.stat().st_size for p in run_dst.iterdir())}
    kept_unfinished: dict[str, Any] = {}
    for key in unfinished if partial else []:
        run_src, run_dst = src / "runs" / key, tmp / "runs" / key
        ck = latest_checkpoint(run_src)
        if ck is None:
            continue
        _copy_run_files(run_src, run_dst)
        shutil.copy2(ck, run_dst / ck.name)
        kept_unfinished[key] = {"checkpoint": ck.name, "iterations_done": _existing_iterations(run_src)}
    kept_curves: dict[str, Any] = {}
    for key in unfinished if curves else []:
        run_src, run_dst = src / "runs" / key, tmp / "runs" / key
        _copy_run_files(run_src, run_dst)
        kept_curves[key] = {"iterations_logged": _logged(run_dst), "iterations_done": _existing_iterations(run_src)}
        (run_dst / CURVE_ONLY).write_text(jsonio.dumps(
            {**kept_curves[key], "note": "archived without checkpoints: a learning curve so far, not resumable"},
            indent=2) + "\n")
    left_out = [f"{k} (unfinished)" for k in unfinished if k not in kept_unfinished and k not in kept_curves]
    _publish(tmp, dst, {"experiment": name, "source": str(src), "runs": runs, "unfinished": kept_unfinished,
                        "curves": kept_curves, "left_out": left_out})
    return {"experiment": name, "out": str(dst), "runs": sorted(runs), "unfinished": sorted(kept_unfinished),
            "curves": sorted(kept_curves), "left_out": left_out,
            "source_bytes": _folder_bytes(src), "bytes": _folder_bytes(dst)}


def archive_run(src: str | Path, dst: str | Path, *, replace: bool = False) -> dict[str, Any]:
    """Write the compact copy of a finished training run folder ``src`` (``tsigl train --out``) to ``dst``:
    :data:`RUN_FILES`, its evaluations ``eval*.json``, the final checkpoint reduced to the policy, and
    ``archive.json``. ``dst`` must not exist unless ``replace``; then it must hold an archive of a run."""
    from tsigl.rl.train import policy_digest, write_policy_checkpoint

    src, dst = Path(src), Path(dst)
    if not (src / "config.json").is_file():
        raise FileNotFoundError(f"no training run at {src} (config.json missing)")
    if src.resolve() == dst.resolve():
        raise ValueError(f"--out {dst} is the run folder itself; archive to another folder")
    ck = _finished_checkpoint(src)
    if ck is None:
        raise ValueError(f"{src} has not finished (no final checkpoint); finish it with `tsigl train ... --resume`"
                         " first")
    if dst.exists():
        if not replace:
            raise FileExistsError(f"{dst} exists; pass --replace to replace it with a fresh archive of {src}")
        old = dst / "archive.json"
        if not old.is_file() or "run" not in json.loads(old.read_text()):
            raise ValueError(f"{dst} is not an archive of a training run; use another --out")
        shutil.rmtree(dst)
    tmp = _fresh_tmp(dst)
    _copy_run_files(src, tmp)
    for ev in sorted(src.glob("eval*.json")):
        shutil.copy2(ev, tmp / ev.name)
    kept = write_policy_checkpoint(ck, tmp / ck.name)
    _publish(tmp, dst, {"run": src.name, "source": str(src), "checkpoint": ck.name,
                        "policy_sha256": policy_digest(kept)})
    return {"run": src.name, "out": str(dst), "checkpoint": ck.name,
            "source_bytes": _folder_bytes(src), "bytes": _folder_bytes(dst)}


def archive(src: str | Path, dst: str | Path, *, replace: bool = False, partial: bool = False,
            curves: bool = False) -> dict[str, Any]:
    """``tsigl archive``: :func:`archive_run` for a training run folder (``config.json``, no ``meta.json``),
    else :func:`archive_experiment`."""
    src = Path(src)
    if (src / "config.json").is_file() and not (src / "meta.json").is_file():
        if partial or curves:
            raise ValueError(f"--{'partial' if partial else 'curves'} is for experiment folders; a single run is "
                             "archived finished")
        return archive_run(src, dst, replace=replace)
    return archive_experiment(src, dst, replace=replace, partial=partial, curves=curves)
