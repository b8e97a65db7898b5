"""``tsigl report``: one page with every experiment's tables, figures, the paper's numbers and the commands.

Reads the experiment folders under ``results/`` (each written by ``tsigl experiment NAME``: ``meta.json``,
``summary.json``, ``table.md``, figures, ``data/``) and writes:

- ``report/index.html``: self-contained (figures embedded as base64 PNG), opens from the disk;
- ``report/README.md``: the same content in markdown, figures copied to ``report/figures/<folder>/``
  and linked by relative paths;

Layout: an overview table (our headline numbers beside the paper's, with the paper's source), then one
section per experiment in the order of :data:`tsigl.experiments.catalog.EXPERIMENTS`: description, the
command that produced it (and any API-only overrides), when it ran and for how long, its tables, notes,
figures, the paper numbers it quotes with their sources, its data files and the package versions.

An experiment folder is a direct subfolder of ``results/`` holding any of the three required files; one
that lacks the others, or lists a figure or data file that is missing, is an error (one line, naming the
folder and the command to rerun). ``results/`` itself may be a single experiment folder.

A folder whose latest call has not finished (``meta.json`` status ``running``: still training, or stopped)
is reported if an earlier call in it finished, since that call's tables cover the runs finished then; its
section says so and names the command that goes on. A folder where no call has finished yet is listed
with its command and left out.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import re
import shutil
from pathlib import Path
from typing import Any

from tsigl.experiments.catalog import EXPERIMENTS

REQUIRED: tuple[str, ...] = ("meta.json", "summary.json", "table.md")


class Unfinished(Exception):
    """An experiment folder whose run is still going (or was interrupted): reported, not an error."""

    def __init__(self, d: Path, status: str, command: str):
        super().__init__(f"{d}: not finished (status {status!r}); resume: {command}")
        self.dir, self.status, self.command = d, status, command


def _some_call_finished(meta: dict[str, Any]) -> bool:
    """Whether a call in the folder ran to its end (and so wrote summary.json and table.md)."""
    return meta.get("status") == "done" or any("end" in s for s in meta.get("sessions", []))


def _read_meta(d: Path) -> dict[str, Any] | None:
    """The folder's meta.json, or None where it is missing or not JSON."""
    try:
        return json.loads((d / "meta.json").read_text())
    except (OSError, ValueError):
        return None


def _unfinished(d: Path, meta: dict[str, Any] | None) -> Unfinished | None:
    """The folder's :class:`Unfinished` if its meta.json (``meta``, as read) says no call in it has finished, else
    None."""
    if meta is None or _some_call_finished(meta) or "command" not in meta:
        return None
    return Unfinished(d, str(meta.get("status")), meta["command"])


def _going_on(meta: dict[str, Any]) -> str | None:
    """For a folder whose latest call has not finished but an earlier one has: what the report says of it."""
    if meta.get("status") == "done":
        return None
    return (f"A later call has not finished (status {meta.get('status')!r}: still training, or stopped; the "
            f"command goes on with it): `{meta.get('command')}`. The tables show the runs finished before it.")


def _load_experiment(d: Path, meta: dict[str, Any] | None) -> dict[str, Any]:
    """The folder's tables and figures, validated; ``meta`` is its meta.json as read (None: missing or invalid)."""
    present = [f for f in REQUIRED if (d / f).exists()]
    missing = [f for f in REQUIRED if f not in present]
    rerun = f"; rerun: {meta['command']}" if meta and "command" in meta else ""
    if missing:
        raise FileNotFoundError(f"{d}: has {', '.join(present)} but no {', '.join(missing)}{rerun}")
    if meta is None:
        raise ValueError(f"{d}/meta.json is not valid JSON; rerun the experiment's command")
    summary = json.loads((d / "summary.json").read_text())
    if not _some_call_finished(meta):
        raise FileNotFoundError(f"{d}: experiment did not finish (status {meta.get('status')!r}){rerun}")
    for key in ("experiment", "title", "tables", "figures", "command"):
        if key not in summary:
            raise ValueError(f"{d}/summary.json lacks {key!r}; regenerate it{rerun}")
    for f in [x["file"] for x in summary["figures"]] + list(summary.get("data", [])):
        if not (d / f).exists():
            raise FileNotFoundError(f"{d}: summary.json lists {f}, which is missing{rerun}")
    listed = {x["file"] for x in summary["figures"]}
    extra = sorted(p.name for p in d.glob("*.png") if p.name not in listed)
    figures = list(summary["figures"]) + [{"file": f, "caption": f} for f in extra]
    return {"dir": d, "meta": meta, "summary": summary, "table_md": (d / "table.md").read_text(), "figures": figures,
            "going_on": _going_on(meta)}


def find_experiments(results: str | Path) -> tuple[list[dict[str, Any]], list[Unfinished]]:
    """The finished experiment folders under ``results`` (validated), in the order of the experiment registry,
    and the unfinished ones (skipped by the report, listed in it); each meta.json is read once."""
    results = Path(results)
    if not results.is_dir():
        raise FileNotFoundError(f"results folder {str(results)!r} does not exist; run `tsigl experiment NAME` first")
    if any((results / f).exists() for f in REQUIRED):
        dirs = [results]
    else:
        dirs = [d for d in sorted(results.iterdir()) if d.is_dir() and any((d / f).exists() for f in REQUIRED)]
    if not dirs:
        raise FileNotFoundError(f"no experiment folders in {str(results)!r} (each needs {', '.join(REQUIRED)}); run "
                                f"`tsigl experiment NAME --out {results}/NAME` first")
    metas = {d: _read_meta(d) for d in dirs}
    unfinished = {d: _unfinished(d, meta) for d, meta in metas.items()}
    if all(u is not None for u in unfinished.values()):
        raise FileNotFoundError(f"no finished experiment in {str(results)!r}: "
                                + "; ".join(str(u) for u in unfinished.values()))
    exps = _sorted(EXPERIMENTS, [_load_experiment(d, metas[d]) for d, u in unfinished.items() if u is None])
    return exps, [u for u in unfinished.values() if u is not None]


def _sorted(registry, exps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    order = {n: i for i, n in enumerate(registry)}
    return sorted(exps, key=lambda e: (order.get(e["summary"]["experiment"], len(order)), e["dir"].name))


def _paper_numbers(obj: Any, where: str = "") -> list[tuple[str, str, str]]:
    """(what, the paper's wording, source) for every PaperNumber dict nested in ``obj``."""
    out = []
    if isinstance(obj, dict) and "source" in obj and "text" in obj:
        out.append((where, obj["text"], obj["source"]))
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out += _paper_numbers(v, f"{where}/{k}" if where else str(k))
    elif isinstance(obj, list):
        names = ("successes", "drops") if len(obj) == 2 else tuple(str(i) for i in range(len(obj)))
        for k, v in zip(names, obj):
            out += _paper_numbers(v, f"{where} {k}".strip())
    return out


def _sessions(meta: dict[str, Any]) -> list[str]:
    out = []
    for s in meta.get("sessions", []):
        wall = s.get("wall_s")
        what = f"{s.get('start', '?')} → {s.get('end', 'unfinished')}"
        if wall is not None:
            what += f" ({wall:.0f} s"
            if s.get("trained") or s.get("skipped"):
                what += f"; trained {len(s['trained'])}, skipped {len(s.get('skipped', []))} finished runs"
            what += ")"
        if s.get("argv"):
            what += f": `{' '.join(s['argv'])}`"
        other = {k: v for k, v in (s.get("versions") or {}).items() if meta.get("versions", {}).get(k) != v}
        if other:  # runs repeat bit for bit only on the same machine and libraries: say where they differed
            what += "; unlike the latest call: " + ", ".join(f"{k} {v}" for k, v in other.items())
        out.append(what)
    return out


def _versions_line(meta: dict[str, Any]) -> str | None:
    """The latest call's versions as one line of text (the sessions list names where others differ)."""
    v = meta.get("versions") or {}
    return "Versions (latest call): " + ", ".join(f"{k} {val}" for k, val in v.items()) if v else None


def _end(meta: dict[str, Any]) -> str:
    return str(meta["end"]) if meta.get("status") == "done" and "end" in meta else "not finished"


def _wall_s(meta: dict[str, Any]) -> float:
    """Wall time of every call so far (the top-level figure is only written when a call ends)."""
    return float(sum(s.get("wall_s", 0) for s in meta.get("sessions", [])) or meta.get("wall_s", 0))


def _tables_md(md: str, levels: int = 1) -> str:
    """table.md from its first table heading on (its title and command repeat the section's), headings demoted."""
    lines = md.splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.startswith("## ")), 0)
    return "\n".join(("#" * levels + ln) if ln.startswith("#") else ln for ln in lines[start:])


def _anchor(e: dict[str, Any]) -> str:
    return e["dir"].name


def _readme(exps: list[dict[str, Any]], unf: list[Unfinished], results: Path, out: Path, cmd: str) -> str:
    L = ["# tsigl: our results beside the paper's", "",
         f"Generated {_dt.datetime.now().astimezone().isoformat(timespec='seconds')} from `{results}` by `{cmd}`.",
         "Every number of ours below was read from the files the listed command wrote; the paper's numbers come "
         "from `tsigl/experiments/paper.py`, each with its place in the paper.", "", "## Overview", "",
         "| experiment | what | ours | paper | paper source |", "|---|---|---|---|---|"]
    for e in exps:
        for h in e["summary"].get("headline", []):
            L.append(f"| [{e['summary']['experiment']}](#{_anchor(e)}) | {h['what']} | {h['ours']} | {h['paper']} | "
                     f"{h['source']} |")
    L += ["", "## Contents", ""] + [f"- [{e['summary']['title']}](#{_anchor(e)}) (`{e['dir']}`)" for e in exps]
    if unf:
        L += ["", "Not finished, so not in this report (the command resumes each):", ""]
        L += [f"- `{u.dir}` (status {u.status}): `{u.command}`" for u in unf]
    for e in exps:
        s, m = e["summary"], e["meta"]
        L += ["", f'<a id="{_anchor(e)}"></a>', "", f"## {s['title']} (`{s['experiment']}`)", "",
              s.get("description", ""), "", f"Paper: {s['paper_figure']}. Folder: `{e['dir']}`.", "",
              "Command that produced it:", "", "```bash", s["command"], "```", ""]
        if e["going_on"]:
            L += [e["going_on"], ""]
        if m.get("api_overrides"):
            L += [f"Plus settings given through the Python API: `{json.dumps(m['api_overrides'])}`", ""]
        L += [f"Ran {m.get('start')} → {_end(m)}, {_wall_s(m):.0f} s of wall time in "
              f"{len(m.get('sessions', []))} session(s):", ""] + [f"- {x}" for x in _sessions(m)] + [""]
        L += [_tables_md(e["table_md"]), ""]
        for f in e["figures"]:
            rel = f"figures/{e['dir'].name}/{f['file']}"
            L += [f"![{f['caption']}]({rel})", "", f"*{f['caption']}*", ""]
        pn = _paper_numbers(s.get("paper", {}))
        if pn:
            L += ["Paper numbers quoted here:", "", "| what | paper | source |", "|---|---|---|"]
            L += [f"| {w} | {t} | {src} |" for w, t, src in pn] + [""]
        if s.get("data"):
            L += ["Raw data: " + ", ".join(f"`{e['dir'] / d}`" for d in s["data"]), ""]
        versions = _versions_line(m)
        if versions:
            L += [versions, ""]
    return "\n".join(L) + "\n"


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}td,th{border:1px solid #ccc;padding:.25em .5em;
vertical-align:top}th{background:#f3f3f3}pre{background:#f6f8fa;padding:.6em;overflow-x:auto}
img{max-width:100%;border:1px solid #eee}figure{margin:1em 0}figcaption{font-size:.85em;color:#555}
.note{font-size:.85em;color:#444}section{border-top:2px solid #e8590c;margin-top:2em}"""


def _inline_html(text: str) -> str:
    """Escape ``text`` for HTML, keeping its markdown code spans (`` `cmd` ``) as ``<code>`` (notes are markdown)."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text))


def _html_table(columns: list[str], rows: list[list[Any]]) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def _html(exps: list[dict[str, Any]], unf: list[Unfinished], results: Path, cmd: str) -> str:
    esc = html.escape
    now = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>tsigl report</title>",
             f"<style>{_CSS}</style></head><body>", "<h1>tsigl: our results beside the paper's</h1>",
             f"<p>Generated {esc(now)} from <code>{esc(str(results))}</code> by <code>{esc(cmd)}</code>. Every number "
             "of ours was read from the files the listed command wrote; the paper's numbers come from "
             "<code>tsigl/experiments/paper.py</code>, each with its place in the paper.</p>", "<h2>Overview</h2>"]
    head_rows = [[e["summary"]["experiment"], h["what"], h["ours"], h["paper"], h["source"]]
                 for e in exps for h in e["summary"].get("headline", [])]
    parts.append(_html_table(["experiment", "what", "ours", "paper", "paper source"], head_rows))
    parts.append("<h2>Contents</h2><ul>" + "".join(
        f"<li><a href='#{esc(_anchor(e))}'>{esc(e['summary']['title'])}</a></li>" for e in exps) + "</ul>")
    if unf:
        parts.append("<p>Not finished, so not in this report (the command resumes each):</p><ul>" + "".join(
            f"<li><code>{esc(str(u.dir))}</code> (status {esc(u.status)}): <code>{esc(u.command)}</code></li>"
            for u in unf) + "</ul>")
    for e in exps:
        s, m = e["summary"], e["meta"]
        parts += [f"<section id='{esc(_anchor(e))}'><h2>{esc(s['title'])} (<code>{esc(s['experiment'])}</code>)</h2>",
                  f"<p>{esc(s.get('description', ''))}</p>",
                  f"<p>Paper: {esc(s['paper_figure'])}. Folder: <code>{esc(str(e['dir']))}</code>.</p>",
                  "<p>Command that produced it:</p>", f"<pre>{esc(s['command'])}</pre>"]
        if e["going_on"]:
            parts.append(f"<p class='note'>{_inline_html(e['going_on'])}</p>")
        if m.get("api_overrides"):
            parts.append(f"<p class='note'>Plus settings given through the Python API: "
                         f"<code>{esc(json.dumps(m['api_overrides']))}</code></p>")
        parts.append(f"<p class='note'>Ran {esc(str(m.get('start')))} → {esc(_end(m))}, "
                     f"{_wall_s(m):.0f} s of wall time.</p><ul class='note'>"
                     + "".join(f"<li>{_inline_html(x)}</li>" for x in _sessions(m)) + "</ul>")
        for t in s["tables"]:
            parts += [f"<h3>{esc(t['title'])}</h3>", _html_table(t["columns"], t["rows"])]
            parts += [f"<p class='note'>{_inline_html(n)}</p>" for n in t.get("notes", [])]
        parts += [f"<p class='note'>{_inline_html(n)}</p>" for n in s.get("notes", [])]
        for f in e["figures"]:
            b64 = base64.b64encode((e["dir"] / f["file"]).read_bytes()).decode()
            parts.append(f"<figure><img alt='{esc(f['file'])}' src='data:image/png;base64,{b64}'>"
                         f"<figcaption>{esc(f['caption'])} (<code>{esc(f['file'])}</code>)</figcaption></figure>")
        pn = _paper_numbers(s.get("paper", {}))
        if pn:
            parts += ["<h3>Paper numbers quoted here</h3>", _html_table(["what", "paper", "source"], pn)]
        if s.get("data"):
            parts.append("<p class='note'>Raw data: " + ", ".join(
                f"<code>{esc(str(e['dir'] / d))}</code>" for d in s["data"]) + "</p>")
        versions = _versions_line(m)
        if versions:
            parts.append(f"<p class='note'>{esc(versions)}</p>")
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts)


def build_report(results: str | Path = "results", out: str | Path = "report") -> dict[str, Any]:
    """Write ``out/index.html`` and ``out/README.md`` from the experiment folders in ``results``."""
    results, out = Path(results), Path(out)
    exps, unf = find_experiments(results)  # validates before anything is written
    cmd = f"tsigl report --results {results} --out {out}"
    out.mkdir(parents=True, exist_ok=True)
    for e in exps:
        dst = out / "figures" / e["dir"].name
        dst.mkdir(parents=True, exist_ok=True)
        for f in e["figures"]:
            shutil.copyfile(e["dir"] / f["file"], dst / f["file"])
    (out / "README.md").write_text(_readme(exps, unf, results, out, cmd))
    (out / "index.html").write_text(_html(exps, unf, results, cmd))
    return {"index": str(out / "index.html"), "readme": str(out / "README.md"),
            "experiments": [e["summary"]["experiment"] for e in exps],
            "unfinished": [str(u.dir) for u in unf],
            "figures": sum(len(e["figures"]) for e in exps)}
