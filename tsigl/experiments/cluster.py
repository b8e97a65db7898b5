"""Experiment grids on a Ray cluster: ``tsigl experiment NAME ... --cluster ray [--address ADDR]``.

Every training run, evaluation (deploy) and step response of the experiment becomes a Ray task that
reserves ``--threads`` CPUs (default 1 under ``--cluster``) as ``num_cpus``; inside it torch and the
simulator use exactly that many threads. The driver (the machine that runs the command) plans, skips
what is finished, submits the rest, and writes the experiment folder as a local call does: the same
``meta.json``, ``summary.json``, tables and figures. Skill 1 (``grasp-force``) trains nothing and runs on
the driver. See ``docs/cluster.md``.

Files. The default: every node sees ``--out`` at the same path (a shared filesystem). The driver checks
that once on every node at the start (a marker file each node must read back); where a node does not see
it, runs go without a shared filesystem instead: a run trains in a temporary folder on its node, one
checkpoint interval (``PPOConfig.save_interval`` iterations) per task, and each task's new files (the
checkpoint, ``metrics.jsonl``, TensorBoard events) come back to the driver, which writes them into the
run folder and sends the newest checkpoint with the next task. An evaluation gets the run's config and
checkpoint the same way.

Faults. A worker that dies mid-task (a node lost, a process killed) is retried by Ray (``max_retries``):
the retried task resumes from the run's newest checkpoint (shared filesystem) or from the one it was sent
(without), so at most one checkpoint interval is redone, never the whole run. An error in the task
itself (a bad setting) is not retried: the other tasks finish, then the error is raised. Finished runs
are on the driver's disk as soon as they finish; running the command again skips them and resumes the
others, as locally.

Progress: one line per run (iteration, steps done, success EMA, drops, ETA and the node it runs on),
printed every ``progress_every`` seconds while ``progress`` is on, and once at the end.
"""

from __future__ import annotations

import dataclasses
import os
import secrets
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tsigl.experiments import runner
from tsigl.experiments.kinds.training import last_metrics_row, progress_line

INSTALL_HINT = "pip install 'tsigl[cluster]'"
DEFAULT_THREADS = 1
"""CPUs (and torch and simulator threads) per task where ``--threads`` is not given."""
MAX_RETRIES = 3
"""Times Ray starts a task again after its worker died."""
REPORT_EVERY = 2.0
"""Seconds between two progress reports of a running task."""
MARKER_PREFIX = ".ray-driver-"


def import_ray():
    """The ``ray`` module, or a one-line ValueError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError(f"--cluster ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def run_experiment_on_ray(cfg: runner.ExperimentConfig, address: str | None = None, argv: list[str] | None = None,
                          log: runner.Log = print, **executor: Any) -> dict[str, Any]:
    """:func:`tsigl.experiments.runner.run_experiment` with every run and evaluation as a Ray task.

    ``address``: the cluster's (``host:port``); None = Ray's own lookup (``RAY_ADDRESS``, then a cluster
    started on this machine, else a new local Ray with this machine's cores). ``executor``: the keyword
    arguments of :class:`RayExecutor`.
    """
    if (cfg.parallel or 1) > 1:
        raise ValueError("parallel applies on this machine; on a Ray cluster every run is a task of its own")
    ray = import_ray()  # before anything is planned or written
    if cfg.threads is None and cfg.calibrate and address is None and not ray.is_initialized():
        best = runner.measured_layout(runner.plan(cfg), log)
        cfg = dataclasses.replace(cfg, threads=best and best["threads"])
    cfg = dataclasses.replace(cfg, threads=cfg.threads or DEFAULT_THREADS)
    runner.plan(cfg)  # every check of the settings and folders, before a Ray starts or meta.json is written
    started = connect(ray, address)
    try:
        _check_cpus(ray, cfg.threads)
        return runner.run_experiment(cfg, argv=argv, log=log, execute=RayExecutor(address, **executor))
    finally:
        if started:
            ray.shutdown()


def connect(ray, address: str | None) -> bool:
    """Connect this process to the Ray cluster at ``address`` (None: Ray's lookup, else a new local Ray) unless
    it is connected already; whether it connected now. A refused connection is a one-line ValueError."""
    if ray.is_initialized():
        return False
    try:
        ray.init(address=address, log_to_driver=False)
    except (ConnectionError, ray.exceptions.AuthenticationError) as e:
        where = f" at {address}" if address else ""
        raise ValueError(f"cannot connect to the Ray cluster{where}: {' '.join(str(e).split())}") from None
    return True


def _check_cpus(ray, threads: int) -> list[dict[str, Any]]:
    """The cluster's live nodes; a one-line ValueError if none has ``threads`` CPUs for a task."""
    nodes = [x for x in ray.nodes() if x.get("Alive")]
    largest = max((x["Resources"].get("CPU", 0) for x in nodes), default=0)
    if largest < threads:
        raise ValueError(f"no node of the Ray cluster has {threads} CPUs (the largest has {largest:g}); lower --threads")
    return nodes


# ---- worker side ---------------------------------------------------------------------------------
class _ProgressBoard:
    """A Ray actor (no CPU): the latest progress report of every task, by run key."""

    def __init__(self) -> None:
        self.state: dict[str, dict[str, Any]] = {}

    def report(self, key: str, info: dict[str, Any]) -> None:
        self.state[key] = info

    def snapshot(self) -> dict[str, dict[str, Any]]:
        return dict(self.state)


def _node() -> str:
    import ray

    return f"{ray.util.get_node_ip_address()} ({ray.get_runtime_context().get_node_id()[:8]})"


def _sees_marker(marker: str, token: str) -> bool:
    try:
        return Path(marker).read_text() == token
    except OSError:
        return False


def _probe(marker: str, token: str) -> tuple[str, bool]:
    return _node(), _sees_marker(marker, token)


class _Reporter(threading.Thread):
    """Inside a training task: sends the run's last metrics line to the progress board every
    :data:`REPORT_EVERY` seconds. ``kill`` (tests): ``(marker file, iteration)``: once that iteration's
    checkpoint exists and the marker does not, write the marker and kill this worker process."""

    def __init__(self, board, key: str, seq: int, run_dir: Path, node: str, kill: tuple[str, int] | None) -> None:
        super().__init__(daemon=True)
        self.board, self.key, self.seq, self.run_dir, self.node, self.kill = board, key, seq, run_dir, node, kill
        self.halt = threading.Event()

    def run(self) -> None:
        last = 0.0
        while not self.halt.wait(0.02 if self.kill else REPORT_EVERY):
            if self.kill and (self.run_dir / f"model_{self.kill[1]}.pt").exists() and not Path(self.kill[0]).exists():
                Path(self.kill[0]).write_text(self.node)
                os.kill(os.getpid(), signal.SIGKILL)
            if time.time() - last >= REPORT_EVERY:
                self.push()
                last = time.time()

    def push(self) -> None:
        row = last_metrics_row(self.run_dir / "metrics.jsonl")
        self.board.report.remote(self.key, {"node": self.node, "seq": self.seq, "row": row and {
            k: row.get(k) for k in ("iteration", "steps_per_env", "consecutive_successes_ema", "drops_total",
                                    "steps_per_s")}})


def _files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _unpack(files: dict[str, bytes], d: Path) -> None:
    """Write ``files`` (relative path -> bytes) under ``d``, each whole (a temporary file renamed)."""
    for rel, data in files.items():
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise ValueError(f"refusing to write {rel!r} outside {d}")
        path = d / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        tmp.replace(path)


def _run_folder(kit: dict[str, bytes] | None, run_dir: Path, marker: str, token: str, stack) -> Path:
    """Where a task works: the run folder itself (shared filesystem, ``kit`` None) or a temporary one holding
    ``kit``."""
    if kit is None:
        if not _sees_marker(marker, token):
            raise RuntimeError(f"node {_node()} does not see the experiment folder at {Path(marker).parent}; "
                               "mount the shared filesystem at the same path on every node")
        return run_dir
    tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="tsigl-")))
    _unpack(kit, tmp)
    return tmp


def _use_threads(threads: int) -> None:
    import torch

    import tsigl.rl.train  # noqa: F401  (it sets torch's threads on import: set ours after it)

    torch.set_num_threads(threads)


def _train_task(job: runner.TrainJob, cfg: runner.ExperimentConfig, kit: dict[str, bytes] | None,
                max_iterations: int | None, board, seq: int, marker: str, token: str,
                kill: tuple[str, int] | None = None) -> dict[str, Any]:
    """Train (resume) ``job`` on this node; ``kit`` None: in its run folder, else in a temporary folder
    holding ``kit`` for ``max_iterations`` iterations, returning the files that are new or changed."""
    import contextlib

    from tsigl.rl.train import train

    _use_threads(cfg.threads)
    node, t0 = _node(), time.time()
    with contextlib.ExitStack() as stack:
        d = _run_folder(kit, job.dir, marker, token, stack)
        reporter = _Reporter(board, job.key, seq, d, node, kill)
        reporter.push()
        reporter.start()
        stack.callback(reporter.halt.set)
        train(task=job.task, method=job.method, envs=job.envs, steps=job.steps, seed=job.seed, out=d, resume=True,
              ppo=job.ppo, progress=False, max_iterations=max_iterations, **runner._task_overrides(cfg))
        reporter.push()
        files = None if kit is None else {k: v for k, v in _files(d).items() if kit.get(k) != v}
    return {"node": node, "cpu": runner.cpu_model(), "wall_s": time.time() - t0, "files": files}


def _eval_task(kind: str, item: dict[str, Any], s: dict[str, Any], cfg: runner.ExperimentConfig,
               kit: dict[str, bytes] | None, board, seq: int, marker: str, token: str) -> dict[str, Any]:
    """An evaluation (``kind`` "eval") or a step response ("step") with settings ``s``, on this node."""
    import contextlib

    _use_threads(cfg.threads)
    node, t0 = _node(), time.time()
    board.report.remote(item["label"], {"node": node, "seq": seq, "row": None})
    with contextlib.ExitStack() as stack:
        run = None if s["run"] is None else str(_run_folder(kit, Path(item["dir"]), marker, token, stack))
        if kind == "step":
            res = runner.step_response(run, item["policy"], cfg)
        else:
            from tsigl.rl.evaluate import evaluate

            res = evaluate(run, policy=item["policy"], task=item["task"], objects=tuple(s["objects"]), envs=s["envs"],
                           seed=s["seed"], max_steps=s["max_steps"], progress=False, method=s.get("method"),
                           **({"ftodg_action": s["ftodg_action"]} if "ftodg_action" in s else {}),
                           **runner._task_overrides(cfg, objects=False))
            if "checkpoint" in res:  # as a local call names it: in the run folder the driver knows
                res["checkpoint"] = str(Path(s["run"]) / Path(res["checkpoint"]).name)
    return {"node": node, "cpu": runner.cpu_model(), "wall_s": time.time() - t0, "result": res}


# ---- driver side ---------------------------------------------------------------------------------
def _kit(d: Path, checkpoint: Path | None) -> dict[str, bytes]:
    """What a task without the shared filesystem needs of run folder ``d``: its config, metrics and one
    checkpoint (none for a run not started yet)."""
    names = ["config.json", "metrics.jsonl"] + ([checkpoint.name] if checkpoint is not None else [])
    return {n: (d / n).read_bytes() for n in names if (d / n).is_file()}


def _segment(job: runner.TrainJob, done: int) -> int:
    """Iterations of the next task of a run without the shared filesystem: up to its next checkpoint."""
    every = job.ppo.save_interval
    return min(job.iterations - done, every - done % every)


class RayExecutor:
    """Runs a plan's training runs, evaluations and step responses as Ray tasks (the ``execute`` of
    :func:`tsigl.experiments.runner.run_experiment`).

    ``address``: see :func:`run_experiment_on_ray`. ``shared_fs``: whether the nodes see ``--out``; None =
    check on every node. ``max_retries``: Ray's, for a task whose worker died. ``progress_every``: seconds
    between two progress blocks. ``kill_after_checkpoint`` (a test hook): ``(run key, marker file,
    iteration)``: the first task of that run to write that iteration's checkpoint writes the marker and
    kills its own process.
    """

    def __init__(self, address: str | None = None, shared_fs: bool | None = None, max_retries: int = MAX_RETRIES,
                 progress_every: float = 60.0, kill_after_checkpoint: tuple[str, str, int] | None = None) -> None:
        if not (isinstance(max_retries, int) and max_retries >= 0):
            raise ValueError(f"max_retries must be an integer >= 0, got {max_retries!r}")
        self.address, self.shared_fs, self.max_retries = address, shared_fs, max_retries
        self.progress_every, self.kill = progress_every, kill_after_checkpoint

    def __call__(self, p: runner.Plan, say: runner.Log, done: Callable[[str], None]) -> tuple[list[str], list[str]]:
        ray = import_ray()
        cfg = p.config
        started = connect(ray, self.address)
        out = p.out.resolve()
        token = secrets.token_hex(16)
        marker = out / f"{MARKER_PREFIX}{token}"
        marker.write_text(token)
        try:
            return _Session(ray, p, cfg, say, done, self, str(marker), token).run()
        finally:
            marker.unlink(missing_ok=True)
            if started:
                ray.shutdown()


def _label(kind: str, item: runner.EvalJob | runner.StepJob) -> str:
    if kind == "eval":
        return f"eval {item.skill} {runner._eval_label(item)}"
    return f"step {item.run.key if item.run is not None else 'ftodg'}"


class _Session:
    """One call's tasks: submits them as their inputs are ready, collects results, shows progress."""

    def __init__(self, ray, p: runner.Plan, cfg: runner.ExperimentConfig, say: runner.Log, done, ex: RayExecutor,
                 marker: str, token: str) -> None:
        self.ray, self.p, self.cfg, self.say, self.done, self.ex = ray, p, cfg, say, done, ex
        self.marker, self.token = marker, token
        self.pending: dict[Any, tuple[str, Any]] = {}
        self.status: dict[str, str] = {}
        """Per run key or evaluation label: "queued" (submitted), "finished", "cached", "failed"."""
        self.seq: dict[str, int] = {}
        """Per name, the number of its latest task, which its progress reports carry."""
        self.failures: list[tuple[str, BaseException]] = []
        self.trained: set[str] = set()
        self.busy: dict[str, float] = {}
        """Per run key, the seconds its tasks of this call took (a run without the shared filesystem has several)."""
        opts = {"num_cpus": cfg.threads, "max_retries": ex.max_retries}
        self.train_fn = ray.remote(_train_task).options(**opts)
        self.eval_fn = ray.remote(_eval_task).options(**opts)

    # -- setup
    def _check_cluster(self) -> None:
        ray, n = self.ray, self.cfg.threads
        nodes = _check_cpus(ray, n)
        if self.ex.shared_fs is None:
            from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

            probe = ray.remote(_probe)
            seen = ray.get([probe.options(num_cpus=0, scheduling_strategy=NodeAffinitySchedulingStrategy(
                x["NodeID"], soft=False)).remote(self.marker, self.token) for x in nodes])
            self.shared = all(ok for _, ok in seen)
            blind = [node for node, ok in seen if not ok]
        else:
            self.shared, blind = self.ex.shared_fs, []
        cpus = sum(x["Resources"].get("CPU", 0) for x in nodes)
        slots = int(sum(x["Resources"].get("CPU", 0) // n for x in nodes))
        self.say(f"Ray cluster: {len(nodes)} node(s), {cpus:g} CPUs; {n} per task, up to {slots} task(s) at a time; "
                 + ("runs write to the shared experiment folder" if self.shared else
                    "no shared filesystem" + (f" (not seen from {', '.join(blind)})" if blind else "")
                    + ": each run's files come back to this machine at every checkpoint"))

    # -- submitting
    def _next(self, name: str) -> int:
        self.seq[name] = self.seq.get(name, 0) + 1
        self.status[name] = "queued"
        return self.seq[name]

    def _submit_run(self, job: runner.TrainJob) -> None:
        done = runner._existing_iterations(job.dir)
        if job.key not in self.busy:
            self.busy[job.key] = 0.0
            self.say(f"{'resuming' if done else 'training'} {job.key}: {job.task}/{job.method} seed {job.seed}, "
                     f"iteration {done}/{job.iterations}")
        kill = self.ex.kill[1:] if self.ex.kill and self.ex.kill[0] == job.key else None
        seq = self._next(job.key)
        if self.shared:
            ref = self.train_fn.remote(dataclasses.replace(job, dir=job.dir.resolve()), self.cfg, None, None,
                                       self.board, seq, self.marker, self.token, kill)
        else:
            from tsigl.rl.train import latest_checkpoint

            ck = latest_checkpoint(job.dir) if job.dir.exists() else None
            ref = self.train_fn.remote(job, self.cfg, _kit(job.dir, ck), _segment(job, done), self.board, seq,
                                       self.marker, self.token, kill)
        self.pending[ref] = ("train", job)

    def _submit_item(self, kind: str, item: runner.EvalJob | runner.StepJob) -> None:
        s = runner._eval_settings(item, self.cfg) if kind == "eval" else runner._step_settings(item, self.cfg)
        run, label = item.run, _label(kind, item)
        info = {"label": label, "policy": item.policy, "task": item.task,
                "dir": None if run is None else str(run.dir.resolve())}
        # a reused run (deploy --runs PATH) may lie outside the shared folder: its checkpoint always travels
        kit = None if run is None or (self.shared and not run.reused) else _kit(run.dir, run.dir / s["checkpoint"])
        ref = self.eval_fn.remote(kind, info, s, self.cfg, kit, self.board, self._next(label), self.marker, self.token)
        self.pending[ref] = (kind, (item, s))

    def _submit_items(self, after: runner.TrainJob | None = None) -> None:
        """The evaluations and step responses of run ``after`` (None: those that wait for no training)."""
        for kind, items in (("eval", self.p.evals), ("step", self.p.steps)):
            for item in items:
                run = item.run
                waits = (run is not None and run.key in self.to_train) or self._waits_for_search(item)
                if (run is not after) if after is not None else waits:
                    continue
                self._submit_or_reuse(kind, item)

    def _submit_or_reuse(self, kind: str, item: runner.EvalJob | runner.StepJob) -> None:
        cached = runner._eval_cached(item, self.cfg) if kind == "eval" else runner._step_cached(item, self.cfg)
        if cached:
            self.status[_label(kind, item)] = "cached"
            self.done(_label(kind, item))
        else:
            self._submit_item(kind, item)

    def _waits_for_search(self, item: runner.EvalJob | runner.StepJob) -> bool:
        """A best-fixed evaluation waits until every level of its search has a result."""
        return any(self.status.get(_label("eval", j)) not in ("finished", "cached") for j in getattr(item, "best_of", ()))

    def _submit_unblocked_best(self) -> None:
        """Submit the best-fixed evaluations whose searches have just ended."""
        for item in self.p.evals:
            if item.best_of and _label("eval", item) not in self.status and not self._waits_for_search(item):
                self._submit_or_reuse("eval", item)

    # -- results
    def _finish_run(self, job: runner.TrainJob, res: dict[str, Any]) -> None:
        self.busy[job.key] += res["wall_s"]
        if res["files"] is not None:
            _unpack(res["files"], job.dir)
        if not job.final_checkpoint.exists():
            if res["files"] is None:
                raise RuntimeError(f"training {job.key} ended without its final checkpoint {job.final_checkpoint}")
            self._submit_run(job)  # the next checkpoint interval
            return
        wall = self.busy[job.key]
        summary = {**runner._run_summary(job), "finished": True, "wall_s_last_session": wall,
                   "node": res["node"], "cpu": res["cpu"]}
        runner._write_json(job.dir / "run_summary.json", summary)
        self.trained.add(job.key)
        self.to_train.discard(job.key)
        self.status[job.key] = "finished"
        self.say(f"finished {job.key} on {res['node']} in {runner._hms(wall)}: success EMA "
                 f"{runner._fmt(summary['consecutive_successes_ema'], 2)}, {summary['drops_total']} drops")
        self.done(job.key)
        self._submit_items(after=job)

    def _finish_item(self, kind: str, item: runner.EvalJob | runner.StepJob, s: dict[str, Any],
                     res: dict[str, Any]) -> None:
        runner._write_json(item.file, {"settings": s, "result": res["result"], "wall_s": res["wall_s"],
                                          "node": res["node"], "cpu": res["cpu"]})
        self.status[_label(kind, item)] = "finished"
        self.say(f"finished {_label(kind, item)} on {res['node']} in {runner._hms(res['wall_s'])}")
        self.done(_label(kind, item))
        self._submit_unblocked_best()

    def _raise_first_failure(self) -> None:
        what, e = self.failures[0]
        cause = getattr(e, "cause", None)
        if isinstance(cause, ValueError | FileNotFoundError | FileExistsError | KeyError):
            raise type(cause)(f"{what}: {cause.args[0] if cause.args else cause}")
        if isinstance(e, self.ray.exceptions.RayTaskError):
            raise RuntimeError(f"{what} failed on the cluster: {e}")
        raise RuntimeError(f"{what}: {e.__class__.__name__} after {self.ex.max_retries} retries ({e}); the finished "
                           f"runs are kept, and the same command resumes the others")

    # -- progress
    def lines(self) -> list[str]:
        """One line per run (state, iteration, steps, success EMA, drops, ETA, node), then one per evaluation."""
        board = self.ray.get(self.board.snapshot.remote())

        def state(name: str, default: str) -> tuple[str, dict[str, Any] | None]:
            st, rep = self.status.get(name, default), board.get(name)
            if st == "queued" and rep and rep["seq"] == self.seq.get(name):
                st = "running"
            return st, rep

        lines = []
        for job in self.p.runs:
            if job.reused:
                continue
            st, rep = state(job.key, "skipped")
            line = progress_line(job, st, (rep or {}).get("row"))
            if rep:
                line += f", on {rep['node']}"
            lines.append(line)
        for kind, items in (("eval", self.p.evals), ("step", self.p.steps)):
            for item in items:
                st, rep = state(_label(kind, item), "waiting")
                lines.append(f"  {_label(kind, item):<20} {st}" + (f", on {rep['node']}" if rep else ""))
        return lines

    def _show(self, head: str) -> None:
        self.say("\n".join([head, *self.lines()]))

    # -- the loop
    def run(self) -> tuple[list[str], list[str]]:
        ray = self.ray
        self._check_cluster()
        self.board = ray.remote(num_cpus=0)(_ProgressBoard).remote()
        self.to_train = {j.key for j in self.p.runs if not j.reused and not j.final_checkpoint.exists()}
        skipped = []
        for job in self.p.runs:
            if job.key in self.to_train:
                self._submit_run(job)
            else:
                if not job.reused:
                    runner._ensure_run_summary(job)
                skipped.append(job.key)
                self.done(job.key)
        self._submit_items()
        last_show = time.time()
        try:
            self._loop(last_show)
        except KeyboardInterrupt:
            for ref in self.pending:
                ray.cancel(ref)  # a KeyboardInterrupt in the task: a training checkpoints, then stops
            if self.pending:
                ray.wait(list(self.pending), num_returns=len(self.pending), timeout=30)
            raise
        finally:
            ray.kill(self.board)
        if self.failures:
            self._raise_first_failure()
        return [j.key for j in self.p.runs if j.key in self.trained], skipped

    def _loop(self, last_show: float) -> None:
        """Collect results as tasks end (submitting what they unblock) until none is pending; show progress."""
        ray = self.ray
        while self.pending:
            ready, _ = ray.wait(list(self.pending), num_returns=1, timeout=1.0)
            for ref in ready:
                kind, what = self.pending.pop(ref)
                name = what.key if kind == "train" else _label(kind, what[0])
                try:
                    res = ray.get(ref)
                    if kind == "train":
                        self._finish_run(what, res)
                    else:
                        self._finish_item(kind, *what, res)
                except Exception as e:  # raised once the other tasks are done: they keep their results
                    self.status[name] = "failed"
                    self.say(f"failed {name}: {e.__class__.__name__}")
                    self.failures.append((name, e))
            if self.cfg.progress and time.time() - last_show >= self.ex.progress_every:
                self._show(f"{self.cfg.name}: {len(self.pending)} task(s) on the cluster")
                last_show = time.time()
        self._show(f"{self.cfg.name}: every task has ended")
