"""The paper's claims, and a few of ours, checked against the results shipped in ``reference-results/``.

``tsigl claims`` prints one row per claim: what is claimed, where the paper shows it, the paper's figure
(from :mod:`tsigl.experiments.paper`), ours computed here from the experiment folders' ``summary.json``,
their per-iteration data (``data/runs/*.csv``) and the raw evaluations (``evals/*.json``), the commands
that made those files, and whether the claim is reproduced: ``True``, ``False``, ``"partial"`` (some of
its parts hold), or ``"missing"`` (the runs it needs are not in the folder). Every row's ``rule`` says how
the verdict is reached, so a reader can redo it by hand. Nothing here is typed in from a run: point
``root`` at another results folder and every row follows its data.

Only the standard library and the small modules :mod:`~tsigl.experiments.paper`, :mod:`~tsigl.experiments.provenance`
and :mod:`~tsigl.experiments.claims_table` (the row and its markdown) are imported, so the command is instant.
"""

from __future__ import annotations

import csv
import json
import math
import shlex
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from tsigl.experiments import paper
from tsigl.experiments.claims_table import (MARKERS, STYLES, ClaimRow, Verdict, marked_block, render_markdown,
                                           replace_block, verdict_text, write_tables)
from tsigl.experiments.provenance import grasp_versions, source_label, task_label, task_revisions
from tsigl.tasks.methods import METHOD_RECORDS, method_revision

#: Iterations averaged for "success EMA over the last 50 iterations" (the experiment tables' window).
WINDOW = 50
#: A number claim is reproduced when our mean reaches this fraction of the paper's value.
CLOSE_ENOUGH = 0.9
#: A run "diverges" when its 50-iteration mean EMA ends below this fraction of its own peak.
DIVERGED = 0.5

OBJECT_LABELS = {"tuna_can": "tuna", "spam_can": "spam", "triangular_prism": "prism", "mustard_bottle": "bottle"}


# ---- reading a results folder ---------------------------------------------------------------------
def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def _pstd(xs: list[float]) -> float:
    """Population std, as the experiment tables print it."""
    m = _mean(xs)
    return math.sqrt(sum((x - m) ** 2 for x in xs) / len(xs))


def _pm(xs: list[float], nd: int = 1) -> str:
    return f"{_mean(xs):.{nd}f}" if len(xs) == 1 else f"{_mean(xs):.{nd}f} ± {_pstd(xs):.{nd}f}"


def _seeds(seeds: list[int]) -> str:
    return f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {', '.join(map(str, seeds))}"


@dataclass
class Results:
    """The experiment summaries and raw evaluations of one results folder."""

    root: Path
    experiments: dict[str, list[tuple[Path, dict]]] = field(default_factory=dict)
    evals: list[tuple[Path, dict]] = field(default_factory=list)

    @classmethod
    def load(cls, root: str | Path) -> Results:
        root = Path(root)
        if not root.is_dir():
            raise FileNotFoundError(f"no results folder at {str(root)!r}")
        res = cls(root)
        for d in sorted(p for p in root.iterdir() if (p / "summary.json").is_file()):
            s = json.loads((d / "summary.json").read_text())
            res.experiments.setdefault(s.get("experiment", d.name), []).append((d, s))
        res.evals = [(p, json.loads(p.read_text())) for p in sorted((root / "evals").glob("*.json"))]
        return res

    def rel(self, p: Path) -> str:
        return p.relative_to(self.root).as_posix()

    def training(self, experiment: str, budget: int) -> tuple[Path, dict] | None:
        """The folder of ``experiment`` whose runs all trained at least ``budget`` steps per env, or None. Of
        several, the newest grasp version's wins (the task the claims are about now; the older folders stay
        the older version's evidence), then the newest revision of the task's preset, then the most seeds."""
        best = None
        for d, s in self.experiments.get(experiment, []):
            res = s.get("results") or {}
            if res and all(r.get("steps_per_env", 0) >= budget for r in res.values()):
                runs = tuple(self.rel(c) for c in sorted(d.glob("runs/*/config.json")))
                rank = (max(grasp_versions(self.root, runs), default=1), max(task_revisions(self.root, runs), default=1),
                        sum(len(r.get("seeds", [])) for r in res.values()))
                if best is None or rank > best[0]:
                    best = (rank, d, s)
        return None if best is None else (best[1], best[2])

    def ema_curve(self, folder: Path, key: str) -> list[float] | None:
        """Per-iteration success EMA of run ``key`` (``data/runs/KEY.csv``), or None."""
        f = folder / "data" / "runs" / f"{key}.csv"
        if not f.is_file():
            return None
        with f.open() as fh:
            return [float(r["consecutive_successes_ema"]) for r in csv.DictReader(fh)]

    def evaluation(self, task: str, match: Callable[[dict], bool]) -> tuple[dict[str, dict], list[Path]]:
        """Per-object results of the evaluations of ``task`` on the paper's evaluation objects that ``match``,
        merged over files, and the files. An evaluation with task settings of its own (``--set k_max=...``,
        recorded as ``task_overrides``) is of another task than the claims', and is left out."""
        objs: dict[str, dict] = {}
        files = []
        for p, e in self.evals:
            if e.get("task_overrides"):
                continue
            if e.get("task") == task and match(e) and set(e.get("objects", {})) & set(paper.DEPLOY_OBJECTS):
                objs.update({o: r | {"envs": e.get("envs")} for o, r in e.get("objects", {}).items()})
                files.append(p)
        return objs, files

    def eval_command(self, e: dict) -> str:
        """The ``tsigl eval`` command of a raw evaluation (its run rewritten to the shipped copy)."""
        objs = ",".join(e.get("objects", {}))
        if e.get("policy") == "ftodg":
            head = f"tsigl eval --policy ftodg --task {e['task']}"
            if e.get("method", "tsigl") != "tsigl":
                head += f" --method {e['method']}"
            if e.get("ftodg_action"):
                head += f" --ftodg-action {e['ftodg_action']:g}"
        else:
            run = Path(e.get("checkpoint", "RUN")).parent
            parts = run.parts
            if "runs" in parts:  # results/EXP/runs/KEY -> the shipped copy, the same policy by its digest
                i = parts.index("runs")
                # the copy keeps the folder's name, or is a folder of the same experiment (EXP-paper)
                folders = [parts[i - 1], *(d.name for d, _ in self.experiments.get(parts[i - 1], []))]
                for name in folders:
                    if (self.root / name / "runs" / parts[i + 1]).is_dir():
                        run = Path(self.root.name) / name / "runs" / parts[i + 1]
                        break
            head = f"tsigl eval --run {run.as_posix()}"
        return f"{head} --objects {objs} --envs {e.get('envs')} --json"


def _experiment_command(s: dict) -> str:
    """The command that gives every run of a summary's table: its last call's, with all seeds and methods."""
    args = shlex.split(s.get("command", ""))
    seeds = sorted({x for r in (s.get("results") or {}).values() for x in r.get("seeds", [])})
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
            continue
        if a in ("--methods", "--seeds"):
            skip = True
            continue
        out.append(a)
    if seeds and len(out) >= 3:
        out[3:3] = ["--seeds", ",".join(map(str, seeds))]
    return shlex.join(out)


# ---- the claims -----------------------------------------------------------------------------------
def _missing(key, claim, figure, paper_text, rule, commands, what="runs not shipped", by="paper") -> ClaimRow:
    return ClaimRow(key, claim, by, figure, paper_text, f"missing: {what}", "missing", rule, tuple(commands))


def _training_rows(r: Results, experiment: str, table: dict[str, tuple[paper.PaperNumber, paper.PaperNumber]],
                   specs: list[tuple]) -> list[ClaimRow]:
    """Rows from one training experiment; ``specs``: (key, claim, figure, paper text, rule, verdict(res))."""
    budget = max(n.at_steps or 0 for pair in table.values() for n in pair)
    found = r.training(experiment, budget)
    rows = []
    for key, claim, figure, paper_text, rule, check in specs:
        cmd = f"tsigl experiment {experiment} --seeds 1,2 --steps {budget} --envs 96"
        if found is None:
            rows.append(_missing(key, claim, figure, paper_text, rule, [cmd],
                                 f"no {experiment} runs of {budget} steps per env"))
            continue
        folder, s = found
        needed = check.methods
        if not all(m in s["results"] for m in needed):
            rows.append(_missing(key, claim, figure, paper_text, rule, [_experiment_command(s)],
                                 f"no {', '.join(m for m in needed if m not in s['results'])} runs"))
            continue
        ours, verdict, extra = check(r, folder, s["results"])
        rows.append(ClaimRow(key, claim, "paper", figure, paper_text, ours, verdict, rule,
                             (_experiment_command(s),), (r.rel(folder / "summary.json"), *extra)))
    return rows


class _Check:
    """A verdict function over a training experiment's ``results``, with the methods it needs."""

    def __init__(self, methods: tuple[str, ...], fn: Callable) -> None:
        self.methods, self.fn = methods, fn

    def __call__(self, r: Results, folder: Path, res: dict) -> tuple[str, Verdict, tuple[str, ...]]:
        out = self.fn(r, folder, res)
        return out if len(out) == 3 else (*out, ())


def _successes(method: str, value: float) -> _Check:
    def fn(r, folder, res):
        x = res[method]
        ours = f"{_pm(x['last50_ema_per_seed'])} ({_seeds(x['seeds'])}, last {WINDOW} iterations)"
        return ours, _mean(x["last50_ema_per_seed"]) >= CLOSE_ENOUGH * value
    return _Check((method,), fn)


def _no_drops(method: str) -> _Check:
    def fn(r, folder, res):
        x = res[method]
        return f"{', '.join(map(str, x['drops_per_seed']))} ({_seeds(x['seeds'])})", all(
            d == 0 for d in x["drops_per_seed"])
    return _Check((method,), fn)


def _parts(ok: list[bool]) -> Verdict:
    return True if all(ok) else ("partial" if any(ok) else False)


def _soft_drop_more(r, folder, res):
    t = res["tsigl"]["drops_mean"]
    soft = [m for m in ("soft1", "soft2", "soft3")]
    ours = "TSIGL {:g}; {}".format(t, ", ".join(f"{m.replace('soft', 'Soft ')} {res[m]['drops_mean']:g}" for m in soft))
    return ours + " (mean over seeds)", _parts([res[m]["drops_mean"] > t for m in soft])


def _soft_lower(r, folder, res):
    t = res["tsigl"]["last50_ema_per_seed"]
    ok, parts = [], []
    for m in ("soft1", "soft2", "soft3"):
        x = res[m]["last50_ema_per_seed"]
        ok.append(_mean(t) - _mean(x) > max(_pstd(t), _pstd(x)))
        parts.append(f"{m.replace('soft', 'Soft ')} {_pm(x)}")
    return f"TSIGL {_pm(t)}; {', '.join(parts)}", _parts(ok)


def _diverge(r, folder, res):
    ok, parts, files = [], [], []
    for m in ("soft1", "soft2"):
        for seed in res[m]["seeds"]:
            ema = r.ema_curve(folder, f"{m}-s{seed}")
            if ema is None or len(ema) < WINDOW:
                return "missing: per-iteration data", "missing"
            files.append(r.rel(folder / "data" / "runs" / f"{m}-s{seed}.csv"))
            roll = [_mean(ema[i - WINDOW:i]) for i in range(WINDOW, len(ema) + 1)]
            ok.append(roll[-1] < DIVERGED * max(roll))
            parts.append(f"{roll[-1] / max(roll):.2f}")
    return f"end / peak of the {WINDOW}-iteration mean: {', '.join(parts)}", _parts(ok), tuple(files)


def _e2e_far_below(r, folder, res):
    t = _mean(res["tsigl"]["last50_ema_per_seed"])
    e = res["e2e"]
    ratio = _mean(e["last50_ema_per_seed"]) / t if t > 0 else math.inf
    ours = (f"{_pm(e['last50_ema_per_seed'], 2)} ({ratio:.0%} of TSIGL's {t:.1f}), "
            f"drops {', '.join(map(str, e['drops_per_seed']))}")
    return ours, ratio < 0.1 and e["drops_mean"] >= 1000


def _nograv(r, folder, res):
    e, z = res["e2e"], res["e2e-nograv"]
    fewer = z["drops_mean"] <= 0.5 * e["drops_mean"]
    ahead = _mean(z["last50_ema_per_seed"]) - _mean(e["last50_ema_per_seed"]) > max(
        _pstd(z["last50_ema_per_seed"]), _pstd(e["last50_ema_per_seed"]))
    ours = (f"{_pm(z['last50_ema_per_seed'], 2)} against e2e's {_pm(e['last50_ema_per_seed'], 2)}; "
            f"drops {z['drops_mean']:g} against {e['drops_mean']:g}")
    return ours, _parts([fewer, ahead])


def _easy(r, folder, res):
    t = res["tsigl"]
    ok = [_mean(t["last50_ema_per_seed"]) >= CLOSE_ENOUGH * 50 and t["drops_mean"] == 0,
          all(_mean(res[m]["last50_ema_per_seed"]) < _mean(t["last50_ema_per_seed"]) for m in ("e2e", "e2e-nograv"))]
    ours = "; ".join(f"{m} {_pm(res[m]['last50_ema_per_seed'])} / {res[m]['drops_mean']:g} drops"
                     for m in ("tsigl", "e2e", "e2e-nograv"))
    return ours, _parts(ok)


def _paper_pair(table, method) -> str:
    s, d = table[method]
    return f"{s.text}; {d.text} drops"


def _training_claims(r: Results) -> list[ClaimRow]:
    A, E, Z = paper.ABLATION_SKILL2, paper.E2E_SKILL3, paper.E2E_SKILL3_EASY
    close = f"reproduced when our mean over seeds reaches {CLOSE_ENOUGH:.0%} of the paper's value"
    rows = _training_rows(r, "ablation-skill2", A, [
        ("skill2-tsigl-successes", "Skill 2: TSIGL's consecutive successes at the paper's budget", "Fig. 5(b)",
         A["tsigl"][0].text, close, _successes("tsigl", A["tsigl"][0].value)),
        ("skill2-tsigl-drops", "Skill 2: TSIGL drops no object in training", "Fig. 5(c)", A["tsigl"][1].text,
         "reproduced when every seed has 0 drops", _no_drops("tsigl")),
        ("skill2-soft-drops", "Skill 2: the soft-penalty methods drop more than TSIGL", "Fig. 5(c)",
         ", ".join(A[m][1].text for m in ("soft1", "soft2", "soft3")) + " against 0",
         "per soft method: mean drops above TSIGL's; all three: yes, some: partial",
         _Check(("tsigl", "soft1", "soft2", "soft3"), _soft_drop_more)),
        ("skill2-soft-successes", "Skill 2: the soft methods end below TSIGL", "Fig. 5(b)",
         "; ".join(f"{m.replace('soft', 'Soft ')} {A[m][0].text}" for m in ("soft1", "soft2", "soft3")),
         f"per soft method: its last-{WINDOW} mean is below TSIGL's by more than either one's spread over seeds",
         _Check(("tsigl", "soft1", "soft2", "soft3"), _soft_lower)),
        ("skill2-soft-diverge", "Skill 2: Soft 1 and Soft 2 diverge", "Fig. 5(b)",
         f"Soft 1: {A['soft1'][0].text}; Soft 2: {A['soft2'][0].text}",
         f"a run diverges when its {WINDOW}-iteration mean EMA ends below {DIVERGED:.0%} of its peak; "
         "every seed: yes, some: partial", _Check(("soft1", "soft2"), _diverge)),
    ])
    rows += _training_rows(r, "e2e-skill3", E, [
        ("skill3-tsigl-successes", "Skill 3: TSIGL's consecutive successes at the paper's budget", "Fig. 7(b)",
         E["tsigl"][0].text, close, _successes("tsigl", E["tsigl"][0].value)),
        ("skill3-tsigl-drops", "Skill 3: TSIGL drops no object in training", "Fig. 7(b)", E["tsigl"][1].text,
         "reproduced when every seed has 0 drops", _no_drops("tsigl")),
        ("skill3-e2e", "Skill 3: end-to-end learning stays far below TSIGL and drops thousands", "Fig. 7(b)",
         _paper_pair(E, "e2e"), "e2e's last-50 mean under 10 % of TSIGL's and at least 1000 drops on average",
         _Check(("tsigl", "e2e"), _e2e_far_below)),
        ("skill3-nograv", "Skill 3: zero gravity halves end-to-end's drops and learns more", "Fig. 7(b)",
         f"{_paper_pair(E, 'e2e-nograv')}, against e2e's {E['e2e'][0].text}; {E['e2e'][1].text}",
         "two parts: at most half e2e's drops; last-50 mean above e2e's by more than either spread over seeds",
         _Check(("e2e", "e2e-nograv"), _nograv)),
    ])
    rows += _training_rows(r, "e2e-skill3-easy", Z, [
        ("skill3-easy", "Simplified skill 3: TSIGL reaches the 50 cap without drops, end-to-end stays below",
         "Fig. 7(c)", f"TSIGL {Z['tsigl'][0].text}; e2e {_paper_pair(Z, 'e2e')}; zero gravity "
         f"{_paper_pair(Z, 'e2e-nograv')}",
         f"two parts: TSIGL's last-50 mean at least {CLOSE_ENOUGH:.0%} of 50 with 0 drops; both e2e below TSIGL",
         _Check(("tsigl", "e2e", "e2e-nograv"), _easy)),
    ])
    return rows


def _grasp_claim(r: Results) -> ClaimRow:
    key, claim, fig = "skill1-grasp", "Skill 1: the FTODG grasp withstands external forces and returns", "Fig. 4"
    text = f"{paper.GRASP_MAX_FORCE.text}; {paper.GRASP_PULSE.text}"
    rule = (f"two parts: the cuboid's worst-direction slip force at least {CLOSE_ENOUGH:.0%} of "
            f"{paper.GRASP_MAX_FORCE.value:g} N; it is not dropped by the pulse")
    cmd = "tsigl experiment grasp-force"
    found = r.experiments.get("grasp-force")
    res = found[-1][1].get("results", {}) if found else {}
    if "cuboid" not in res:
        return _missing(key, claim, fig, text, rule, [cmd], "no grasp-force results")
    c = res["cuboid"]
    ok = [c["max_force_n"] is not None and c["max_force_n"] >= CLOSE_ENOUGH * paper.GRASP_MAX_FORCE.value,
          c.get("return_error_mm") is not None]
    ours = f"cuboid slips at {c['max_force_n']:.1f} N (worst direction); return error {c.get('return_error_mm')} mm"
    return ClaimRow(key, claim, "paper", fig, text, ours, _parts(ok), rule, (found[-1][1].get("command", cmd),),
                    (r.rel(found[-1][0] / "summary.json"),))


def _trained(seed: int, method: str = "tsigl") -> Callable[[dict], bool]:
    """Evaluations of the trained ``method`` run of ``seed`` (run folders are named METHOD-sSEED)."""
    return lambda e: e.get("policy") == "trained" and f"/{method}-s{seed}/" in e.get("checkpoint", "")


def _ftodg(action: float, method: str = "tsigl") -> Callable[[dict], bool]:
    """Evaluations of constant FTODG gains ``action`` through ``method``'s filter."""
    return lambda e: (e.get("policy") == "ftodg" and float(e.get("ftodg_action") or 0.0) == action
                      and e.get("method", "tsigl") == method)


def _deploy_claim(r: Results, skill: str, task: str) -> ClaimRow:
    key = f"deploy-{skill}"
    claim = f"{skill.replace('skill', 'Skill ')}: deployed TSIGL beats fixed-gain FTODG on every evaluation object"
    gain = paper.DEPLOY_GAIN[skill].text
    text = f"{gain} (FTODG / TSIGL: " + ", ".join(
        f"{paper.DEPLOY[(skill, 'ftodg', o)].text} / {paper.DEPLOY[(skill, 'tsigl', o)].text}"
        for o in paper.DEPLOY_OBJECTS) + ")"
    rule = "per seed and object: TSIGL's mean above mid-gain FTODG's; every pair: yes, some: partial"
    base, base_files = r.evaluation(task, _ftodg(0.0))
    seeds = {s: r.evaluation(task, _trained(s)) for s in (1, 2)}
    seeds = {s: v for s, v in seeds.items() if all(o in v[0] for o in paper.DEPLOY_OBJECTS)}
    cmds = [f"tsigl eval --policy ftodg --task {task} --objects eval --envs 96 --json"]
    if not seeds or not all(o in base for o in paper.DEPLOY_OBJECTS):
        have = [r.rel(p) for _, files in seeds.values() for p in files]
        if not seeds:
            return _missing(key, claim, "Fig. 8", text, rule, cmds, "TSIGL's evaluations not shipped")
        envs = sorted({seeds[s][0][o]["envs"] for s in seeds for o in paper.DEPLOY_OBJECTS})
        shipped = "; ".join(f"{OBJECT_LABELS[o]} " + ", ".join(f"{seeds[s][0][o]['mean_consecutive_successes']:.1f}"
                                                               for s in seeds) for o in paper.DEPLOY_OBJECTS)
        what = f"fixed-gain FTODG not shipped; TSIGL ({_seeds(sorted(seeds))}, {'/'.join(map(str, envs))} envs): {shipped}"
        return replace(_missing(key, claim, "Fig. 8", text, rule, cmds, what), sources=tuple(have))
    pairs, parts = _above_baseline(seeds, base)
    files = base_files + [p for _, fs in seeds.values() for p in fs]
    cmds = [r.eval_command(e) for p, e in r.evals if p in files]
    return ClaimRow(key, claim, "paper", "Fig. 8", text, "FTODG / TSIGL: " + "; ".join(parts), _parts(pairs), rule,
                    tuple(cmds), tuple(r.rel(p) for p in files))


def _above_baseline(seeds: dict, base: dict) -> tuple[list[bool], list[str]]:
    """Per evaluation object and seed, whether TSIGL's mean consecutive successes beat the fixed-gain
    ``base``'s, and one "object base / seed, seed" text per object."""
    pairs, parts = [], []
    for o in paper.DEPLOY_OBJECTS:
        ts = [seeds[s][0][o]["mean_consecutive_successes"] for s in seeds]
        b = base[o]["mean_consecutive_successes"]
        pairs += [t > b for t in ts]
        parts.append(f"{OBJECT_LABELS[o]} {b:.1f} / {', '.join(f'{t:.1f}' for t in ts)}")
    return pairs, parts


def _best_fixed_claim(r: Results, skill: str, task: str, method: str = "tsigl") -> ClaimRow:
    """The learnt gains of ``method`` against the best fixed gain through the same filter, chosen on the
    training objects (``tsigl best-fixed``), per evaluation object."""
    name = "TSIGL" if method == "tsigl" else method
    key = f"{skill}-learnt-vs-best-fixed" + ("" if method == "tsigl" else f"-{method}")
    who = "TSIGL beats" if method == "tsigl" else f"{method}'s learnt gains beat"
    claim = (f"{skill.replace('skill', 'Skill ')}: {who} the best fixed gain"
             + ("" if method == "tsigl" else f" through {method}") + " (of the training objects) on every evaluation object")
    rule = (f"per seed and object: {name}'s mean above the best fixed gain's by more than two standard errors of the "
            "difference (std / √envs of each); every pair: yes, some: partial")
    search_cmd = f"tsigl best-fixed --task {task} --method {method} --set threads=1 --json"
    # the search over the paper's gain range (a search with another k_max explores the range, it is not the bar)
    found = [(p, e) for p, e in r.evals if e.get("task") == task and "best_action" in e and e.get("method") == method
             and "k_max" not in e.get("task_overrides", {})]
    if not found:
        return _missing(key, claim, "—", "not in the paper", rule, [search_cmd], "best-fixed search not shipped",
                        by="ours")
    search_file, search = found[-1]
    a = float(search["best_action"])
    base, base_files = r.evaluation(task, _ftodg(a, method))
    seeds = {s: r.evaluation(task, _trained(s, method)) for s in (1, 2)}
    seeds = {s: v for s, v in seeds.items() if all(o in v[0] for o in paper.DEPLOY_OBJECTS)}
    eval_cmd = (f"tsigl eval --policy ftodg --task {task}" + ("" if method == "tsigl" else f" --method {method}")
                + f" --ftodg-action {a:g} --objects eval --envs 96 --json")
    if not seeds or not all(o in base for o in paper.DEPLOY_OBJECTS):
        what = f"{name}'s evaluations not shipped" if not seeds else f"the best fixed gain (a = {a:+.2f}) not evaluated"
        return replace(_missing(key, claim, "—", "not in the paper", rule, [search_cmd, eval_cmd], what, by="ours"),
                       sources=(r.rel(search_file),))
    pairs, parts = [], []
    for o in paper.DEPLOY_OBJECTS:
        b = base[o]
        ts = [seeds[s][0][o] for s in seeds]
        for t in ts:
            se = math.sqrt(t["std"] ** 2 / t["envs"] + b["std"] ** 2 / b["envs"])
            pairs.append(t["mean_consecutive_successes"] - b["mean_consecutive_successes"] > 2 * se)
        parts.append(f"{OBJECT_LABELS[o]} {b['mean_consecutive_successes']:.1f} / "
                     + ", ".join(f"{t['mean_consecutive_successes']:.1f}" for t in ts))
    files = base_files + [p for _, fs in seeds.values() for p in fs]
    gain = (a + 1) / 2 * float(search.get("k_max", float("nan")))
    seeds_text = "" if len(seeds) == 2 else f" ({_seeds(sorted(seeds))})"
    return ClaimRow(key, claim, "ours", "—", "not in the paper",
                    f"best fixed a = {a:+.2f} (gain {gain:g}) / {name}{seeds_text}: " + "; ".join(parts),
                    _parts(pairs), rule, (search_cmd, *(r.eval_command(e) for p, e in r.evals if p in files)),
                    (r.rel(search_file), *(r.rel(p) for p in files)))


def _step_claim(r: Results) -> ClaimRow:
    key, claim = "step-response", "Skill 3: after one orientation step, TSIGL is more accurate than FTODG"
    rule = "TSIGL's mean error over the last second below FTODG's"
    found = r.experiments.get("step-response")
    res = found[-1][1].get("results", {}) if found else {}
    t = [v for k, v in res.items() if k.startswith("TSIGL")]
    f = [v for k, v in res.items() if k.startswith("FTODG")]
    if not (t and f):
        return _missing(key, claim, "Fig. 9", paper.STEP_RESPONSE.text, rule,
                        ["tsigl experiment step-response --seeds 1 --runs skill3=RUN"], "no step-response results")
    te, fe = t[0]["final_error_rad"], f[0]["final_error_rad"]
    return ClaimRow(key, claim, "paper", "Fig. 9", paper.STEP_RESPONSE.text,
                    f"{te:.3f} rad against FTODG's {fe:.3f}", te < fe, rule, (found[-1][1].get("command", ""),),
                    (r.rel(found[-1][0] / "summary.json"),))


def _friction_claim(r: Results) -> ClaimRow:
    key, claim = "skill2-friction-rows", "Skill 2: our friction rows (tsigl-friction) cut TSIGL's training drops"
    rule = "tsigl-friction's mean drops below tsigl's at the paper's budget"
    budget = paper.ABLATION_SKILL2["tsigl"][0].at_steps or 0
    found = r.training("safety-skill2", budget)
    cmd = f"tsigl experiment safety-skill2 --methods tsigl,tsigl-friction --seeds 1,2 --steps {budget} --envs 96"
    if found is None or not {"tsigl", "tsigl-friction"} <= set(found[1]["results"]):
        return _missing(key, claim, "—", "not in the paper", rule, [cmd],
                        f"no safety-skill2 runs of tsigl and tsigl-friction at {budget} steps per env", by="ours")
    folder, s = found
    t, f = s["results"]["tsigl"], s["results"]["tsigl-friction"]
    return ClaimRow(key, claim, "ours", "—", "not in the paper",
                    f"drops {f['drops_mean']:g} against {t['drops_mean']:g}", f["drops_mean"] < t["drops_mean"], rule,
                    (_experiment_command(s),), (r.rel(folder / "summary.json"),))


#: the paper-budget training of tsigl-safe per skill: its experiment, budget and the shipped tsigl runs it stands beside
SAFE_TRAINING: tuple[tuple[str, str, str, int, str], ...] = (
    ("skill 2", "skill2-reposition", "safety-skill2", 40000, "ablation-skill2"),
    ("skill 3", "skill3-reorient", "safety-skill3", 25000, "e2e-skill3"),
)


def _safe_training_claim(r: Results) -> ClaimRow:
    key = "safe-training"
    claim = "tsigl-safe: 0 drops at the paper's budget, training and deployment, skills 2 and 3"
    rule = ("per skill: every tsigl-safe seed (two per skill) drops nothing in training, nor its policy in the "
            "shipped deployments on the evaluation objects; any drop: no; none so far with runs missing: partial")
    cmds, sources, parts = [], [], []
    held: list[bool | None] = []  # per skill: None while its runs or deployments are missing
    for skill, task, experiment, budget, paper_experiment in SAFE_TRAINING:
        cmds.append(f"tsigl experiment {experiment} --methods tsigl-safe --seeds 1,2 --steps {budget} --envs 96")
        found = r.training(experiment, budget)
        safe = (found[1]["results"].get("tsigl-safe") if found else None) or {}
        if not safe:
            held.append(None)
            parts.append(f"{skill}: no runs")
            continue
        base = r.training(paper_experiment, budget)
        t = (base[1]["results"].get("tsigl") if base else None) or {}
        deployed = {s: r.evaluation(task, _trained(s, "tsigl-safe")) for s in safe["seeds"]}
        dep = {s: sum(int(v["drops"]) for v in objs.values()) for s, (objs, _) in deployed.items() if objs}
        dropped = any(d > 0 for d in (*safe["drops_per_seed"], *dep.values()))
        complete = len(safe["seeds"]) >= 2 and len(dep) == len(safe["seeds"])
        held.append(False if dropped else (True if complete else None))
        text = (f"{skill}: training {', '.join(map(str, safe['drops_per_seed']))} ({_seeds(safe['seeds'])})"
                + (f" (tsigl: {', '.join(map(str, t['drops_per_seed']))})" if t else ""))
        text += (f", deployment {', '.join(str(dep[s]) for s in sorted(dep))} ({_seeds(sorted(dep))})" if dep
                 else ", deployment not shipped")
        parts.append(text)
        files = [p for _, fs in deployed.values() for p in fs]
        sources += [r.rel(found[0] / "summary.json"), *(r.rel(p) for p in files)]
        cmds += [r.eval_command(e) for p, e in r.evals if p in files]
    if all(p.endswith(": no runs") for p in parts):
        return _missing(key, claim, "—", "not in the paper", rule, cmds, "no paper-budget tsigl-safe runs", by="ours")
    # a drop anywhere is a no; no drop so far, with runs or deployments still missing, is partial
    verdict: Verdict = False if False in held else (True if all(held) else "partial")
    return ClaimRow(key, claim, "ours", "—", "not in the paper", "drops: " + "; ".join(parts), verdict, rule,
                    tuple(cmds), tuple(sources))


#: what the stress claim needs: per skill, every policy on all eight objects, through tsigl-safe
STRESS_POLICIES: tuple[str, ...] = ("random", "bang-bang", "kmax")
STRESS_STEPS: int = 1_000_000
#: K_max through tsigl-safe keeps at least this share of the paper filter's per-goal rate, per object
STRESS_RATE_SHARE: float = 0.95


def _stress_runs(r: Results, task: str) -> tuple[str, dict[tuple[str, str], tuple[Path, dict]]]:
    """The shipped stress folder (``stress-1e6*``) the claim reads for ``task``, and its (method, policy) -> run
    of ``task`` at the method's own settings (no ``--set``). Of the folders that hold the claim's whole set
    (tsigl-safe under every policy, tsigl at K_max), the newest grasp version's and task revision's
    (:attr:`tsigl.tasks.config.TaskConfig.task_revision`), and of those the newest revision of tsigl-safe
    (:attr:`tsigl.tasks.methods.Method.revision`); where none does, the one that holds the most of it."""
    found = []
    for d in sorted(r.root.glob("stress-1e6*")):
        runs, versions, revisions = {}, set(), set()
        for f in sorted(d.glob("*/result.json")):
            res = json.loads(f.read_text())
            if res.get("task") == task and not res.get("task_overrides"):
                runs[(res["method"], res["policy"])] = (f, res)
                versions.add((res.get("grasp_version", 1), res.get("task_revision", 1)))
                if res["method"] == "tsigl-safe":
                    revisions.add(res.get("method_revision", 1))
        need = [("tsigl-safe", p) for p in STRESS_POLICIES] + [("tsigl", "kmax")]
        have = sum(k in runs for k in need)
        # one folder, one revision: a folder whose tsigl-safe runs mix revisions holds no whole set
        whole = have == len(need) and len(revisions) == 1
        rank = (whole, max(versions, default=(1, 1)) if whole else (0, 0), max(revisions, default=1) if whole else 0,
                have)
        found.append((rank, d.name, runs))
    if not found:
        return "stress-1e6", {}
    _, name, runs = max(found, key=lambda x: x[0])
    return name, runs


def _rate_share(safe: dict, base: dict) -> tuple[float, float | None]:
    """``safe``'s per-goal rate over ``base``'s (two stress summaries of one object), and its binomial standard
    error where both count their goals (first order in the two rates' errors; the goals of one env are taken
    as independent, so it is a lower bound on the spread of a rerun with other seeds)."""
    share = safe["goal_success_rate"] / base["goal_success_rate"]
    if not all(x.get("goals_ended") for x in (safe, base)):
        return share, None
    rel = [(1.0 - x["goal_success_rate"]) / (x["goal_success_rate"] * x["goals_ended"]) for x in (safe, base)]
    return share, share * math.sqrt(sum(rel))


def _stress_claim(r: Results) -> ClaimRow:
    key = "safe-stress"
    claim = f"tsigl-safe: 0 drops in 10⁶ stress env-steps per skill, ≥ {STRESS_RATE_SHARE:.0%} of tsigl's K_max goal rate"
    rule = (f"per skill: 0 drops in >= {STRESS_STEPS:,} env-steps of random, bang-bang and K_max gains on all eight "
            f"objects, and per evaluation object K_max's per-goal rate through tsigl-safe >= {STRESS_RATE_SHARE} x "
            f"tsigl's (each share shown ± its binomial standard error where the runs count their goals)")
    cmds, sources, ok, held, parts = [], [], [], [], []
    for skill, task in (("skill 2", "skill2-reposition"), ("skill 3", "skill3-reorient")):
        folder, runs = _stress_runs(r, task)
        cmds += [f"benchmarks/stress_million.sh tsigl-safe 48 870 reference-results/{folder} {task}",
                 f"tsigl stress --task {task} --method tsigl --policy kmax --objects all --envs 48 --steps 870 "
                 f"--seed 1 --threads 1 --json"]
        safe = [runs.get(("tsigl-safe", p)) for p in STRESS_POLICIES]
        base = runs.get(("tsigl", "kmax"))
        if not all(safe) or base is None:
            return _missing(key, claim, "—", "not in the paper", rule, cmds, f"no {skill} stress runs of tsigl-safe "
                            "and tsigl", by="ours")
        steps = sum(x[1]["total"]["env_steps"] for x in safe)
        drops = sum(x[1]["total"]["drops"] for x in safe)
        kmax = runs[("tsigl-safe", "kmax")][1]["objects"]
        shares = {o: _rate_share(kmax[o], base[1]["objects"][o])
                  for o in paper.DEPLOY_OBJECTS if o in kmax and o in base[1]["objects"]}
        held.append(drops == 0 and steps >= STRESS_STEPS)
        ok += [held[-1]] + [v >= STRESS_RATE_SHARE for v, _ in shares.values()]
        revision = runs[("tsigl-safe", "kmax")][1].get("method_revision", 1)
        # named once the method has had a second definition: which one these figures are of
        named = revision != 1 or method_revision("tsigl-safe") != 1
        parts.append(f"{skill}{f' (tsigl-safe revision {revision})' if named else ''}: {drops} in {steps:,}, "
                     + ", ".join(
            f"{OBJECT_LABELS[o]} {v:.3f}" + ("" if se is None else f" ± {se:.3f}") for o, (v, se) in shares.items()))
        sources += [r.rel(x[0]) for x in (*safe, base)]
    # a drop anywhere is a no, however the goal rates compare
    verdict = _parts(ok) if all(held) else False
    return ClaimRow(key, claim, "ours", "—", "not in the paper", "drops; K_max rate over tsigl's: " + "; ".join(parts),
                    verdict, rule, tuple(cmds), tuple(sources))


def claims(root: str | Path = "reference-results") -> list[ClaimRow]:
    """Every claim of the paper (in its order) and ours, judged against the results folder ``root``."""
    r = Results.load(root)
    rows = [_grasp_claim(r), *_training_claims(r), _deploy_claim(r, "skill2", "skill2-reposition"),
            _deploy_claim(r, "skill3", "skill3-reorient"), _step_claim(r),
            _best_fixed_claim(r, "skill2", "skill2-reposition"), _best_fixed_claim(r, "skill3", "skill3-reorient"),
            _best_fixed_claim(r, "skill2", "skill2-reposition", "tsigl-safe"),
            _best_fixed_claim(r, "skill3", "skill3-reorient", "tsigl-safe"),
            _friction_claim(r), _stress_claim(r), _safe_training_claim(r)]
    # which definition of a method a row's figures are of, once one has had a second
    changed = {name: m.revision for name, m in METHOD_RECORDS.items() if m.revision != 1}
    return [replace(x, task=source_label(r.root, x.sources, changed)) for x in rows]


__all__ = ["MARKERS", "STYLES", "ClaimRow", "Results", "claims", "grasp_versions", "marked_block", "render_markdown",
           "replace_block", "task_label", "task_revisions", "verdict_text", "write_tables"]
