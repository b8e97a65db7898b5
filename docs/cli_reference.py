"""Write docs/cli.md from the ``tsigl`` command's own help: ``python docs/cli_reference.py``."""

from __future__ import annotations

import os
from pathlib import Path

import typer
from typer.testing import CliRunner

from tsigl.cli import app

OUT = Path(__file__).resolve().parent / "cli.md"


#: Written by hand (the help cannot show a file format); kept here so that regenerating keeps it.
OWN_OBJECTS = """## Your own objects

`--objects` of `stress`, `eval` and `train` (and `--object` of `render` and `grasp-test`) takes, besides
catalog names and `train`/`eval`/`all`, the path of a JSON file describing an object, alone or in a
comma-separated list with names: `--objects cube,examples/objects/small_box.json`. Nobody tuned on these
objects: the hand grasps them with the grasps it generates for them on first use (about 10-25 s per object
and finger set on one core), cached like the catalog's. Under `--method tsigl-safe` (or `--set
grasp_screen=true`) the grasps are also screened on first use: each is held at K_max through the paper's
filter in 16 randomized envs for 600 control steps, and those that drop the object are left out (1-3 min
per object on one core, cached too). If every grasp drops it, that is a one-line error that says what to
try, before anything is simulated (see [Long commands](#long-commands-every-object-checked-first-every-finished-one-kept)).

```json
{
  "name": "small_box",
  "kind": "box",
  "size": [0.017, 0.014, 0.012],
  "mass": 0.035,
  "friction": 0.8
}
```

| field | meaning |
|---|---|
| `kind` | `box`, `cylinder`, `sphere` or `mesh` (a convex solid; a non-convex mesh is grasped as its convex hull) |
| `size` | box: half extents `[x, y, z]`, m; cylinder: `[radius, half height]`, m, axis along z; sphere: `[radius]`, m; not for a mesh |
| `vertices` | mesh: `[[x, y, z], ...]`, m, at least 4 points that are not coplanar |
| `file` | mesh, instead of `vertices`: an OBJ or binary STL file, its path relative to the JSON file (read by MuJoCo) |
| `scale` | mesh, optional: factor on the vertices or the file's coordinates (0.001 for a file in mm); default 1 |
| `mass` | kg, > 0 |
| `friction` | sliding friction coefficient with the fingertips, > 0 (randomized per env around it, as for the catalog) |
| `name` | optional, default the file's stem: letters, digits and `_.+-`, not a catalog name; names its grasp file and drop log |

The object is grasped as its file gives it, its mesh centred on its volume centroid: y points from the
fingers to the thumb, x across the fingers, z along the palm normal. Turn a mesh so that flat faces look
along y (the thumb) and roughly at 210 and 330 degrees in the xy plane (the fingers), as
[examples/objects/hex_prism.obj](../examples/objects/hex_prism.obj) does. The grasp workspace, measured by
generating grasps of swept boxes and cylinders, is 8-120 mm across the fingers, 10-70 mm between thumb and
fingers and 6-60 mm along the palm normal; a file outside it is refused. Inside it the grasp generation
decides: four fingers (skill 3) need an object at least ~24 mm across the fingers. Where it finds no stable grasp, the
command stops with one line that says so and gives the sizes of the catalog's objects (22-44 mm between thumb
and fingers, 37-76 mm across, 17-40 mm along the normal). Every other mistake (missing file, malformed JSON,
unknown kind or field, missing, negative or NaN size, mass or friction, too few or coplanar vertices) is
one line too, exit code 2.

Examples: [small_box.json](../examples/objects/small_box.json) (34 x 28 x 24 mm, 35 g),
[ball.json](../examples/objects/ball.json) (a 40 mm sphere, 40 g) and
[hex_prism.json](../examples/objects/hex_prism.json) (a hexagonal prism from an OBJ file in mm, 33 mm across
the flats, 30 mm long, 45 g):

```bash
tsigl stress --task skill2-reposition --method tsigl-safe --policy kmax --objects examples/objects/small_box.json --json
tsigl train --objects examples/objects/hex_prism.json --out runs/hex --steps 4000
tsigl eval --run runs/hex --objects examples/objects/hex_prism.json,eval --envs 16 --json
```

**Identifiers.** An object file's identifier is its absolute path: that string is what `TaskConfig.objects`,
a run's `config.json` and its `grasp_files`, and the result keys of `stress` and `eval` hold, and
`tsigl.objects.get_object` reads the file again in whichever process needs the object (a subprocess, or a
Ray worker that sees the same file system). So a run
trained on a file resumes and evaluates from any directory while the file stays where it was; its
`--resume` must name the same objects. The grasp cache key hashes the object's content (sizes, vertices,
mass, friction, name), not its path: an edited file never reuses a stale grasp, and `--resume` of a run whose
file has changed since is refused (`grasp file of ... -> ...`). `tsigl experiment` takes catalog objects only.
"""

#: Written by hand too: how the commands that loop over objects check them first and keep what finished.
LONG_COMMANDS = """## Long commands: every object checked first, every finished one kept

`stress`, `eval` and `best-fixed` run one object after another (`best-fixed`: each gain level on each
object), minutes each at many envs. None of them throws finished work away:

- **Checked before simulating.** Before the first step, every object of `--objects` is made ready as its
  task will use it: its file parsed, its grasps loaded or generated, and under `--method tsigl-safe` (or
  `--set grasp_screen=true`) its grasp screen read or run, with a progress bar on stderr over the objects
  whose grasps or screen have to be made. Every object that cannot run is named, one line each in the
  list's order, with exit code 2, and nothing is simulated. `train --objects` checks its objects the same
  way before its first iteration. Where the screen rejects every grasp of an object from a file, its line
  says what to try, as far as each applies: its grasps unscreened (`--set grasp_screen=false`), there with
  a lower K_max (`--set k_max=...`; the screen itself always holds the task preset's K_max, so a lower
  `k_max` with the screen on changes nothing), the other finger set (`--set fingers=th,ff,mf,rf`, not for
  skill 3, which needs four fingers), or a higher `friction` in the object's file.
- **Kept as they finish.** Each object's result is appended to `finished.jsonl` in the results folder the
  moment the object finishes: `--out DIR`, else a new `results/COMMAND-YYYYmmdd-HHMMSS` (git-ignored),
  which the command names on stderr. The folder also holds `settings.json` (every setting the results
  depend on, written before the first object runs), `result.json` (the whole result, as printed) and, for
  `stress`, the per-drop evidence `drops_OBJECT.jsonl`.
- **After an error or a Ctrl-C.** An object that fails partway is named under `errors` in the result and
  on stderr, one line each, and the objects after it still run; `--json` prints every finished object
  with the `errors`, and the exit code is 2. A Ctrl-C stops at the object it interrupts: the finished ones
  stay on disk (with `--json` they are printed, the interrupted one under `errors`), the command says
  where, and the exit code is 130.
- **Resume.** `--out DIR --resume` skips the objects that DIR holds and runs the others, so the object
  list may grow or change (`best-fixed` resumes per level and object, so `--levels` may change too). A
  folder made under other settings is refused, naming every field that differs (`seed 0 -> 2;
  task_overrides.k_max (unset) -> 1500.0`), and so, without `--resume`, is a folder that already holds a
  run. The thread count is not a setting: it changes only the speed.
- **One writer per folder.** While a command writes a folder (these, and `tsigl train --out` and
  `tsigl experiment --out`), a second command on it is refused in one line naming the first and its pid
  (`'results/mine' is being written by tsigl stress (pid 4242); wait for it to end, or give another
  --out`), so that a `--resume` started while the run still goes cannot mix two runs in it. The lock is the
  system's and ends with the process, so a killed run leaves none behind; the folder keeps a small
  `.lock` file naming the last writer.

```bash
tsigl stress --method tsigl-safe --objects A.json,B.json,C.json,D.json --out results/mine --json
# a Ctrl-C during C keeps A and B; the same command with --resume runs C and D
tsigl stress --method tsigl-safe --objects A.json,B.json,C.json,D.json --out results/mine --json --resume
```
"""


def main() -> None:
    os.environ.update({"COLUMNS": "110", "NO_COLOR": "1", "TERM": "dumb"})
    runner = CliRunner()
    group = typer.main.get_command(app)
    parts = ["# `tsigl` command reference\n",
             "Generated from the command's own `--help` by `python docs/cli_reference.py`; the main commands,\n"
             "with examples, are in the [README](../README.md#main-commands).\n"]
    names = [[n] for n in group.commands if n != "bench"] + [["bench", n] for n in group.commands["bench"].commands]
    for args in [[]] + sorted(names, key=lambda a: a != ["demo"]):
        text = runner.invoke(app, [*args, "--help"], prog_name="tsigl", terminal_width=110).output
        text = "\n".join(line.rstrip() for line in text.splitlines()).strip("\n")
        parts.append(f"## `tsigl {' '.join(args)}`\n\n```text\n{text.rstrip()}\n```\n" if args else
                     f"```text\n{text.rstrip()}\n```\n")
    parts += [OWN_OBJECTS, LONG_COMMANDS]
    OUT.write_text("\n".join(parts))


if __name__ == "__main__":
    main()
