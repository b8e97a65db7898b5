"""``tsigl report`` on a synthetic results folder written in the experiments' output format."""

import html
import json
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pytest

from tsigl.experiments import paper
from tsigl.experiments.runner import markdown_tables
from tsigl.experiments.report import build_report

CMD_ABL = "tsigl experiment ablation-skill2 --seeds 1,2 --steps 64 --envs 8 --out results/ablation-skill2"
CMD_GF = "tsigl experiment grasp-force --out results/grasp-force --objects cuboid"


def _png(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path, dpi=20)
    plt.close(fig)


def _experiment(d, name, title, command, table, headline, paper_block, figures=("fig.png",)):
    d.mkdir(parents=True)
    for f in figures:
        _png(d / f)
    (d / "data").mkdir()
    (d / "data" / "curves.csv").write_text("method,steps,ema_mean\ntsigl,32,12.34\n")
    summary = {"experiment": name, "title": title, "description": f"{title}, synthetic", "paper_figure": "Fig. X",
               "command": command, "tables": [table], "headline": headline, "notes": ["a synthetic note"],
               "figures": [{"file": f, "caption": f"caption of {f}"} for f in figures], "data": ["data/curves.csv"],
               "paper": paper_block, "results": {}}
    (d / "summary.json").write_text(json.dumps(summary))
    (d / "table.md").write_text(markdown_tables(summary))
    meta = {"experiment": name, "title": title, "command": command, "argv": command.split(), "api_overrides": {},
            "status": "done", "start": "2026-01-01T00:00:00+00:00", "end": "2026-01-01T01:00:00+00:00",
            "wall_s": 3600.0, "versions": {"python": "3.11", "mujoco": "9.9.9"},
            "sessions": [{"start": "2026-01-01T00:00:00+00:00", "end": "2026-01-01T01:00:00+00:00", "wall_s": 3600.0,
                          "command": command, "argv": command.split(), "trained": ["tsigl-s1"], "skipped": []}]}
    (d / "meta.json").write_text(json.dumps(meta))


@pytest.fixture
def results(tmp_path):
    res = tmp_path / "results"
    succ, drops = paper.ABLATION_SKILL2["tsigl"]
    _experiment(res / "ablation-skill2", "ablation-skill2", "Skill 2 ablation", CMD_ABL,
                {"title": "ablation table", "columns": ["method", "success EMA, final", "paper: successes", "paper: drops"],
                 "rows": [["TSIGL", "12.34", succ.text, drops.text]], "notes": ["table note"]},
                [{"what": "TSIGL: success EMA", "ours": "12.34 / 0", "paper": f"{succ.text} / {drops.text}",
                  "source": succ.source}],
                {"tsigl": [vars(succ), vars(drops)]}, figures=("learning_curves.png",))
    _experiment(res / "grasp-force", "grasp-force", "Skill 1", CMD_GF,
                {"title": "grasp table", "columns": ["object", "slip force (N)", "paper"],
                 "rows": [["cuboid", "9.02", paper.GRASP_MAX_FORCE.text]]},
                [{"what": "slip force, cuboid", "ours": "9.02 N", "paper": paper.GRASP_MAX_FORCE.text,
                  "source": paper.GRASP_MAX_FORCE.source}],
                {"max_force": vars(paper.GRASP_MAX_FORCE)}, figures=("slip_force.png", "pulse.png"))
    _png(res / "grasp-force" / "extra.png")  # a figure not listed in summary.json is shown too
    (res / "not-an-experiment").mkdir()  # folders without any experiment file are ignored
    return res


def test_report_has_every_section_the_paper_numbers_and_the_commands(results, tmp_path):
    out = tmp_path / "report"
    rep = build_report(results, out)
    assert rep["experiments"] == ["grasp-force", "ablation-skill2"]  # registry order, not alphabetical
    assert rep["figures"] == 4
    page = (out / "index.html").read_text()
    md = (out / "README.md").read_text()
    for text in (CMD_ABL, CMD_GF, "12.34", "9.02", "~39 at 8k steps, 44 at ~40k steps", "held up to 8.6 N",
                 paper.GRASP_MAX_FORCE.source, "a synthetic note", "table note", "caption of pulse.png", "mujoco 9.9.9"):
        assert html.escape(text) in page, text
        assert text in md, text
    assert page.count("data:image/png;base64,") == 4 and "<img" in page  # self-contained
    assert page.index("id='grasp-force'") < page.index("id='ablation-skill2'")
    # README links copied figures by relative paths that exist
    for f in ("grasp-force/slip_force.png", "grasp-force/pulse.png", "grasp-force/extra.png",
              "ablation-skill2/learning_curves.png"):
        assert f"](figures/{f})" in md and (out / "figures" / f).exists()
    # overview: our headline beside the paper's
    assert "| [ablation-skill2](#ablation-skill2) | TSIGL: success EMA | 12.34 / 0 | ~39 at 8k steps, 44 at ~40k " \
           "steps / 0 |" in md
    assert "| cuboid | 9.02 | held up to 8.6 N |" in md


def test_a_call_on_another_machine_is_named_in_the_session_list(results, tmp_path):
    # runs repeat bit for bit only on the same CPU and libraries, so an earlier call elsewhere is shown
    ab = results / "ablation-skill2"
    meta = json.loads((ab / "meta.json").read_text())
    meta["versions"]["cpu"] = "CPU B (avx2)"
    first = {**meta["sessions"][0], "versions": {"python": "3.11", "mujoco": "9.9.9", "cpu": "CPU A (avx512f avx2)"}}
    meta["sessions"] = [first, {**meta["sessions"][0], "versions": dict(meta["versions"])}]
    (ab / "meta.json").write_text(json.dumps(meta))
    build_report(results, tmp_path / "r")
    md = (tmp_path / "r" / "README.md").read_text()
    section = md[md.index("## Skill 2 ablation"):]
    lines = [x for x in section.splitlines() if x.startswith("- 2026-01-01T00:00:00+00:00 →")]
    assert len(lines) == 2 and lines[0].endswith("; unlike the latest call: cpu CPU A (avx512f avx2)")
    assert "unlike" not in lines[1]  # the latest call's own record matches


def test_report_fails_clearly_on_missing_files(results, tmp_path):
    (results / "ablation-skill2" / "summary.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"ablation-skill2: has meta.json, table.md but no summary.json; "
                                                r"rerun: tsigl experiment ablation-skill2"):
        build_report(results, tmp_path / "r1")
    assert not (tmp_path / "r1").exists()  # nothing written before the check
    (results / "grasp-force" / "pulse.png").unlink()
    (results / "ablation-skill2" / "table.md").unlink()
    (results / "ablation-skill2" / "meta.json").unlink()
    with pytest.raises(FileNotFoundError, match="summary.json lists pulse.png, which is missing"):
        build_report(results, tmp_path / "r2")
    (results / "grasp-force" / "meta.json").write_text('{"status": "done", ')  # cut off mid-write
    with pytest.raises(ValueError, match=r"grasp-force/meta.json is not valid JSON"):
        build_report(results, tmp_path / "r3")


def _first_call_running(meta):
    """``meta`` as the runner leaves it while a folder's first call trains: status running, no session ended."""
    started = {k: v for k, v in meta["sessions"][0].items() if k in ("start", "command", "argv")}
    return {**{k: v for k, v in meta.items() if k not in ("end", "wall_s")}, "status": "running", "sessions": [started]}


def test_a_later_call_still_running_keeps_the_earlier_tables(results, tmp_path):
    # a second call (another seed) has started in a folder whose first call finished: the runner has set
    # status running and a new command; the tables on disk are the first call's, and the report shows them
    ab = results / "ablation-skill2"
    meta = json.loads((ab / "meta.json").read_text())
    later = CMD_ABL.replace("--seeds 1,2", "--seeds 3")
    meta.update(status="running", command=later)
    meta["sessions"].append({"start": "2026-01-02T00:00:00+00:00", "command": later, "argv": later.split()})
    (ab / "meta.json").write_text(json.dumps(meta))
    rep = build_report(results, tmp_path / "r")
    assert rep["experiments"] == ["grasp-force", "ablation-skill2"] and rep["unfinished"] == []
    md = (tmp_path / "r" / "README.md").read_text()
    section = md[md.index("## Skill 2 ablation"):]
    assert f"```bash\n{CMD_ABL}\n```" in section  # the command behind the tables, not the running one
    assert f"A later call has not finished (status 'running': still training, or stopped; the command goes on " \
           f"with it): `{later}`" in section
    assert "→ not finished, 3600 s of wall time in 2 session(s)" in section and "12.34" in section
    page = (tmp_path / "r" / "index.html").read_text()
    assert f"<code>{html.escape(later)}</code>" in page and page.count("A later call has not finished") == 1
    assert f"`{html.escape(later)}`" not in page  # markdown code spans become <code>, not literal backticks


def test_report_lists_unfinished_and_fails_on_empty_or_missing_results(results, tmp_path):
    # a first call still running (meta.json only, as the runner leaves it mid-way) is listed, not reported
    gf = results / "grasp-force"
    meta = json.loads((gf / "meta.json").read_text())
    (gf / "meta.json").write_text(json.dumps(_first_call_running(meta)))
    (gf / "summary.json").unlink()
    rep = build_report(results, tmp_path / "r0")
    assert rep["experiments"] == ["ablation-skill2"] and rep["unfinished"] == [str(gf)]
    md = (tmp_path / "r0" / "README.md").read_text()
    assert f"- `{gf}` (status running): `{CMD_GF}`" in md and "## Skill 1" not in md
    assert html.escape(CMD_GF) in (tmp_path / "r0" / "index.html").read_text()
    # nothing finished at all: an error naming the resume commands
    am = json.loads((results / "ablation-skill2" / "meta.json").read_text())
    (results / "ablation-skill2" / "meta.json").write_text(json.dumps(_first_call_running(am)))
    with pytest.raises(FileNotFoundError, match=r"no finished experiment in .*resume: tsigl experiment"):
        build_report(results, tmp_path / "r")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match="no experiment folders in"):
        build_report(empty, tmp_path / "r")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        build_report(tmp_path / "missing", tmp_path / "r")
    r = subprocess.run([sys.executable, "-m", "tsigl.cli", "report", "--results", str(tmp_path / "missing")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("error: results folder") and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
