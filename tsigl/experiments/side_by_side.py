"""An experiment's training runs side by side on this machine, each in a process of its own
(``tsigl experiment NAME --parallel N``).

Lockstep physics scales poorly across threads, so on few cores ``k`` runs of ``cores / k`` threads each train
faster in all than one run after another on every core: ``tsigl bench layouts`` measures it, and
``--calibrate`` takes its best layout. Each run computes in its process what it computes in-process, number
for number, at the same threads. Evaluations and step responses still follow in this process, once every
run has ended.

A signal to this process (Ctrl-C, SIGTERM) is passed on to every run: each checkpoints its last finished
iteration and stops, and the experiment resumes from there. A run that fails stops the others the same way.
The processes are started fresh (``spawn``), so a script that runs an experiment side by side must do so under
``if __name__ == "__main__":``.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import multiprocessing.connection
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from tsigl.experiments.catalog import ExperimentConfig, Log
from tsigl.experiments.kinds.training import _train_job, last_metrics_row, progress_line
from tsigl.experiments.plan import TrainJob

PROGRESS_EVERY = 300.0
"""Seconds between two progress blocks (one line per run) while the runs train."""


def _log_line(msg: str) -> None:
    print(msg, flush=True)


def _run(job: TrainJob, cfg: ExperimentConfig, conn) -> None:
    """In a worker process: train (resume) ``job``, then send ("ran", bool) or ("error", the exception)."""
    try:
        conn.send(("ran", _train_job(job, cfg, _log_line)))
    except KeyboardInterrupt as e:  # stopped by a signal, after checkpointing
        conn.send(("stopped", str(e)))
    except BaseException as e:  # noqa: BLE001  (the driver raises it again, whatever it is)
        try:
            conn.send(("error", e))
        except Exception:  # an exception that does not pickle: its type and text
            conn.send(("error", RuntimeError(f"{type(e).__name__}: {e}")))
    finally:
        conn.close()


class _Lanes:
    """The live worker processes, at most ``n`` at a time."""

    def __init__(self, n: int) -> None:
        self.n, self.ctx = n, mp.get_context("spawn")  # fresh interpreters: no torch or MuJoCo pools inherited
        self.live: dict[Any, tuple[Any, TrainJob]] = {}  # receiving end -> (process, job)

    def start(self, job: TrainJob, cfg: ExperimentConfig) -> None:
        recv, send = self.ctx.Pipe(duplex=False)
        proc = self.ctx.Process(target=_run, args=(job, cfg, send), name=f"tsigl-{job.key}", daemon=False)
        proc.start()
        send.close()
        self.live[recv] = (proc, job)

    def finished(self, timeout: float | None = None) -> list[tuple[TrainJob, tuple[str, Any]]]:
        """Wait for a run to end, at most ``timeout`` seconds; each that ended with what it sent."""
        out = []
        for recv in multiprocessing.connection.wait(list(self.live), timeout):
            proc, job = self.live.pop(recv)
            try:
                msg = recv.recv()
            except EOFError:  # the process died without a word (killed, out of memory)
                msg = None
            proc.join()
            if msg is None:
                msg = ("error", RuntimeError(f"the process training {job.key} ended with exit code {proc.exitcode} "
                                             f"and no result; resume the experiment to continue the run"))
            out.append((job, msg))
        return out

    def stop(self) -> None:
        """Ask every live run to checkpoint and stop, and wait for them."""
        for proc, _ in self.live.values():
            if proc.is_alive():
                proc.terminate()  # SIGTERM: train() finishes its iteration, checkpoints and stops
        for recv, (proc, _) in list(self.live.items()):
            proc.join()
            recv.close()
        self.live.clear()


def _progress(jobs: list[TrainJob], state: dict[str, str]) -> str:
    """A block of one line per run: its state, iteration, success EMA, drops and ETA."""
    return "\n".join(["runs side by side:"] + [progress_line(j, state.get(j.key, "waiting"), last_metrics_row(
        j.dir / "metrics.jsonl")) for j in jobs if not j.reused])


def train_side_by_side(jobs: list[TrainJob], cfg: ExperimentConfig, log: Log, done: Callable[[str], None],
                       progress_every: float | None = None) -> tuple[list[str], list[str]]:
    """Train (resume) ``jobs``, ``cfg.parallel`` at a time, each in its own process; the run keys that
    trained and those that were finished already, each run's key passed to ``done`` as it ends. While
    ``cfg.progress``, a block of one line per run is logged every ``progress_every`` seconds (default
    :data:`PROGRESS_EVERY`) and once at the end. A run that fails, or a signal, stops the others at their
    next checkpoint and is raised here."""
    wcfg = dataclasses.replace(cfg, progress=False)  # a bar per process would garble the terminal
    every = PROGRESS_EVERY if progress_every is None else progress_every
    state: dict[str, str] = {}
    trained, skipped, stopped = [], [], []
    todo = []
    for job in jobs:  # what is finished needs no process of its own
        if job.reused or job.final_checkpoint.exists():
            _train_job(job, cfg, log)  # trains nothing; writes a missing run summary
            skipped.append(job.key)
            state[job.key] = "skipped"
            done(job.key)
        else:
            todo.append(job)
    lanes = _Lanes(cfg.parallel)
    # a SIGTERM to this process stops the runs as a Ctrl-C does (signals reach only the main thread)
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _raise_interrupt) if main else None
    try:
        shown = time.monotonic()
        while todo or lanes.live:
            while todo and len(lanes.live) < lanes.n:
                job = todo.pop(0)
                lanes.start(job, wcfg)
                state[job.key] = "running"
            if cfg.progress and time.monotonic() - shown >= every:
                log(_progress(jobs, state))
                shown = time.monotonic()
            wait = max(0.01, every - (time.monotonic() - shown)) if cfg.progress else None
            for job, (kind, value) in lanes.finished(wait):
                if kind == "error":
                    log(f"{job.key} failed: {value}; stopping the other runs at their next checkpoint")
                    todo.clear()
                    lanes.stop()
                    raise value
                if kind == "stopped":
                    stopped.append(job.key)
                    state[job.key] = "stopped"
                    continue
                (trained if value else skipped).append(job.key)
                state[job.key] = "finished" if value else "skipped"
                done(job.key)
        if cfg.progress:
            log(_progress(jobs, state))
        if stopped:
            raise KeyboardInterrupt(f"{', '.join(stopped)} stopped at a checkpoint; resume the experiment to go on")
        order = {job.key: i for i, job in enumerate(jobs)}  # the plan's order, not the order they ended in
        trained.sort(key=order.get)
        skipped.sort(key=order.get)
    except KeyboardInterrupt:
        todo.clear()
        if lanes.live:
            print("stopping the runs at their next checkpoint", file=sys.stderr, flush=True)
        lanes.stop()
        raise
    finally:
        if main:
            signal.signal(signal.SIGTERM, old)
    return trained, skipped


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


__all__ = ["train_side_by_side"]
