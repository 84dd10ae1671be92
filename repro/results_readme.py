"""Keep the summary tables of results/<preset>/README.md equal to the committed files they summarise.

    python repro/results_readme.py --preset cpu            # rewrite every generated block
    python repro/results_readme.py --preset cpu --check    # exit 1, naming the stale blocks

A reproduction's README is prose around figures, and its figures must be the committed reports'
own. So a summary table is not typed: the README marks where it goes,

    <!-- generated: avg mujoco -->
    <!-- end generated -->

and this fills the block from the report files beside the README, in results/<preset>/
(tests/test_committed_results.py runs --check's comparison over every committed one). The kinds:

    avg SIM     each task's models: training seeds, AVG TSR and AVG GSR with their 95% intervals
                (SIM/table1.md's AVG column, SIM/table1_cells.csv's seeds)
    verdicts    each of Table 1's claims in each simulator and across them, and the cross-simulator
                claim, with the count of each verdict per simulator (crosssim/claims.md)
    drops       each model's AVG TSR in its own simulator and in the other, and the drop
                (crosssim.md's task tables)
    perception SIM
                each task's depth student and grasp detector on held-out demo frames, over the
                ten exposures (mean and range): AbsRel per camera, the share of frames with a
                detection and of grasps within tolerance with the student's and the true depth
                (SIM/<task>/perception_{depth,grasp}.csv, `srg perception eval`)
    times       the run's wall time over its invocations and each stage kind's stages: how many,
                their minutes (median and range) and their hours side by side
                (pipeline_time.json, which repro/collect_run.py writes from the event log)
    table FILE HEADING
                the table under `## HEADING` in the report FILE (a path from the README's
                folder, `../checks/README.md` too), as it is: e.g.
                `table mujoco/table1.md Training seeds`, `table mujoco/table1.md By target object`

Prose around a block says what the numbers mean; the numbers stay the files'.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from srg.files import read_csv, write_text_atomic
from srg.layout import Layout
from srg.report.table import display_names, percent, round_half_away

BEGIN = re.compile(r"^<!-- generated: (?P<spec>[^>]*?) -->$")
END = "<!-- end generated -->"
VERDICTS = ("holds", "fails", "inconclusive", "not evaluated")


class ReadmeError(ValueError):
    pass


@dataclass(frozen=True)
class Reports:
    """The report files beside a README (results/<preset>/), by the names the README gives them."""
    folder: Path

    def file(self, name: str) -> Path:
        path = self.folder / name
        if not path.exists():
            raise ReadmeError(f"{path} does not exist: the block summarises it (run `srg report` first)")
        return path

    @staticmethod
    def cite(name: str) -> str:
        return f"`{os.path.normpath(name)}`"


def _markdown_tables(text: str) -> list[tuple[str, list[list[str]]]]:
    """Every pipe table of a markdown text with the `## ` heading it sits under, as rows of
    stripped cells, header first, the rule under it dropped."""
    tables, current, heading = [], [], ""
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set("-: ") for c in cells):
                current.append(cells)
            continue
        if current:
            tables.append((heading, current))
            current = []
        if line.startswith("## "):
            heading = line[3:].strip()
    return tables


def _table_with(source: Path, tables, header_starts: list[str]) -> list[list[str]]:
    for _, rows in tables:
        if rows[0][:len(header_starts)] == header_starts:
            return rows
    raise ReadmeError(f"{source}: no table whose header starts with {' | '.join(header_starts)}")


# The numbers are copied as the reports print them (not formatted again from their CSVs), so that
# the README and the report it summarises cannot round one value two ways.


def avg_block(reports: Reports, sim: str) -> list[str]:
    """| Task | Model | seeds | AVG TSR [95%] | AVG GSR [95%] |: <sim>/table1.md's AVG column, and
    each model's training seeds from <sim>/table1_cells.csv."""
    source = reports.file(f"{sim}/table1.md")
    rows = _table_with(source, _markdown_tables(source.read_text()), ["Task", "Model", "Metric"])
    avg = rows[0].index("AVG")
    task_name, variant_name, _ = display_names()
    seeds = {(task_name(r["task"]), variant_name(r["variant"])): r["train_seeds"]
             for r in read_csv(reports.file(f"{sim}/table1_cells.csv"))}
    models: dict[tuple[str, str], dict[str, str]] = {}
    for row in rows[1:]:
        models.setdefault((row[0], row[1]), {})[row[2]] = row[avg]
    out = ["| Task | Model | Training seeds | AVG TSR [95%] | AVG GSR [95%] |", "|---|---|---|---|---|"]
    out += [f"| {task} | {model} | {seeds.get((task, model), '—')} | {by.get('TSR', '—')} | {by.get('GSR', '—')} |"
            for (task, model), by in models.items()]
    return out + ["", f"From {reports.cite(f'{sim}/table1.md')} (its AVG column; every exposure's cell is there) "
                      f"and {reports.cite(f'{sim}/table1_cells.csv')} (the training seeds)."]


def _verdict(cell: str) -> str:
    return cell.strip("*")


def verdicts_block(reports: Reports) -> list[str]:
    """Each claim's verdict per simulator and across them, from crosssim/claims.md's two tables."""
    source = reports.file("crosssim/claims.md")
    tables = _markdown_tables(source.read_text())
    own = _table_with(source, tables, ["#", "Claim", "Verdict"])
    by_sim = next((rows for _, rows in tables if rows[0][-1] == "across the simulators"), None)
    if by_sim is None:
        raise ReadmeError(f"{source}: no table of the claims per simulator (its last column: across the simulators)")
    sims = by_sim[0][2:-1]
    out = ["| # | Claim (paper) | " + " | ".join(sims) + " | across the simulators |",
           "|---|---|" + "---|" * (len(sims) + 1)]
    out += ["| " + " | ".join(row) + " |" for row in by_sim[1:]]
    counts = {sim: Counter(_verdict(row[2 + i]) for row in by_sim[1:]) for i, sim in enumerate(sims)}
    out += ["", f"Verdicts of the {len(by_sim) - 1} claims: " + "; ".join(
        f"{sim} " + ", ".join(f"{counts[sim][v]} {v}" for v in VERDICTS if counts[sim][v]) for sim in sims) + "."]
    for row in own[1:]:
        out += ["", f"Across the simulators: {row[1]}: {row[2]} ({row[3]})."]
    return out + ["", f"From {reports.cite('crosssim/claims.md')} (the numbers behind each simulator's verdicts: "
                      f"{reports.cite('<sim>/claims.md')})."]


def drops_block(reports: Reports) -> list[str]:
    """Each model's AVG TSR at home and away, and the paired drop: crosssim.md's task tables."""
    source = reports.file("crosssim.md")
    out = ["| Task | Model | Trained in → evaluated in | At home [95%] | Away [95%] | Drop [95%] |",
           "|---|---|---|---|---|---|"]
    found = False
    for task, rows in _markdown_tables(source.read_text()):
        header = rows[0]
        if header[0] != "Variant" or not any(h.startswith("drop ") for h in header):
            continue
        found = True
        for row in rows[1:]:
            cell = dict(zip(header, row))
            for h in header:
                if not h.startswith("drop "):
                    continue
                train, evaluated = h[len("drop "):].split("→")
                away = cell.get(f"{train}→{evaluated} TSR", "—")
                if away == "—":
                    continue
                out.append(f"| {task} | {row[0]} | {train} → {evaluated} | {cell.get(f'{train}→{train} TSR', '—')} | "
                           f"{away} | {cell[h]} |")
    if not found:
        raise ReadmeError(f"{source}: no task table with a drop column")
    return out + ["", f"From {reports.cite('crosssim.md')} (AVG TSR over the ten exposures; the drop is at home minus away, "
                      "paired over the trials and training seeds)."]


def _spread(values: list[float], fmt) -> str:
    return f"{fmt(statistics.mean(values))} ({fmt(min(values))}–{fmt(max(values))})"


def perception_block(reports: Reports, sim: str) -> list[str]:
    """Each task's perception models over the exposures: SIM/<task>/perception_{depth,grasp}.csv,
    one row per depth provider evaluated. Means over the exposures are computed
    here: the perception evaluation writes its curves, not their summary."""
    from srg.perception.evaluate import ANGLE_TOLERANCE_DEG, POSITION_TOLERANCE_M
    from srg.tasks import TASKS

    task_name, _, _ = display_names()
    folder = reports.folder / sim
    tasks = [t for t in TASKS.names() if (folder / t / "perception_depth.csv").exists()
             or (folder / t / "perception_grasp.csv").exists()]
    if not tasks:
        raise ReadmeError(f"{folder}: no task has perception results (run `srg perception eval`)")
    absrel = lambda v: round_half_away(v, 3)
    tol = f"{POSITION_TOLERANCE_M * 100:g} cm and {ANGLE_TOLERANCE_DEG:g}°"
    out = [f"| Task | depth | front AbsRel | wrist AbsRel | grasp detected (%) | grasp within {tol} (%) "
           f"| within, with the true depth (%) |", "|---|---|---|---|---|---|---|"]
    for task in tasks:
        depth_file, grasp_file = folder / task / "perception_depth.csv", folder / task / "perception_grasp.csv"
        depth = read_csv(depth_file) if depth_file.exists() else []
        grasp = read_csv(grasp_file) if grasp_file.exists() else []
        providers = sorted({r["depth_provider"] for r in depth + grasp})
        for provider in providers:
            cams = {cam: [float(r["abs_rel"]) for r in depth if r["depth_provider"] == provider and r["camera"] == cam]
                    for cam in ("front", "wrist")}
            g = [r for r in grasp if r["depth_provider"] == provider]
            cells = [_spread(cams[c], absrel) if cams[c] else "—" for c in ("front", "wrist")]
            cells += [_spread([float(r[k]) for r in g], percent) if g else "—"
                      for k in ("detection_rate", "within_tol", "within_tol_oracle_depth")]
            out.append(f"| {task_name(task)} | {provider} | " + " | ".join(cells) + " |")
    return out + ["", f"From {reports.cite(f'{sim}/<task>/perception_depth.csv')} and "
                      f"{reports.cite(f'{sim}/<task>/perception_grasp.csv')} (the held-out demo frames of each "
                      "exposure; each cell the mean over the ten exposures, their range in parentheses; the curves: "
                      f"{reports.cite(f'{sim}/plots/perception_<task>.png')})."]


def times_block(reports: Reports) -> list[str]:
    """Wall time and stage times from pipeline_time.json (`srg.pipeline.events.read_event_log`'s output)."""
    source = reports.file("pipeline_time.json")
    times = json.loads(source.read_text())
    by_kind: dict[str, list[float]] = {}
    for name, seconds in times["stage_seconds"].items():
        by_kind.setdefault(name.split(" ", 1)[0], []).append(seconds / 60)
    out = ["| Stage kind | Stages | Minutes each: median (range) | Hours, summed (stages ran side by side) |",
           "|---|---:|---|---:|"]
    for kind, minutes in by_kind.items():
        median, low, high = (round_half_away(x, 1) for x in (statistics.median(minutes), min(minutes), max(minutes)))
        out.append(f"| {kind} | {len(minutes)} | {median} ({low}–{high}) "
                   f"| {round_half_away(times['kind_seconds'][kind] / 3600, 2)} |")
    runs = times["invocations"]
    unended = sum(not r["ended"] for r in runs)
    out += ["", f"Wall time: **{times['wall_seconds'] / 3600:.2f} h** over {len(runs)} invocations of the pipeline, "
                f"each from its plan to its last event"
            + (f"; {unended} of them have no end (stopped), and each of those whose log is its own machine's "
               f"ran on for less than the alive interval after its last event: at most "
               f"{times['unlogged_at_most_seconds'] / 3600:.2f} h more in all." if unended else ".")]
    return out + ["", f"From {reports.cite('pipeline_time.json')} (every stage's and invocation's seconds; the table "
                      f"of invocations: `python repro/pipeline_time.py --events --log "
                      f"results/{reports.folder.name}/pipeline_events.log`). A stage's "
                      "minutes add up its runs over invocations, a training's steps redone after a stop included."]


def table_block(reports: Reports, name: str, heading: str) -> list[str]:
    """The pipe table under `## heading` in one report file, unchanged."""
    source = reports.file(name)
    for under, rows in _markdown_tables(source.read_text()):
        if under == heading:
            width = len(rows[0])
            return (["| " + " | ".join(rows[0]) + " |", "|" + "---|" * width]
                    + ["| " + " | ".join(row) + " |" for row in rows[1:]]
                    + ["", f"From {reports.cite(name)} ({heading}" + (
                        f"; the files it names are in {reports.cite(str(Path(name).parent))}"
                        if name.startswith("..") else "") + ")."])
    raise ReadmeError(f"{source}: no table under a heading `## {heading}`")


def block(spec: str, reports: Reports) -> list[str]:
    kind, *args = spec.split()
    if kind == "avg" and len(args) == 1:
        return avg_block(reports, args[0])
    if kind == "verdicts" and not args:
        return verdicts_block(reports)
    if kind == "drops" and not args:
        return drops_block(reports)
    if kind == "perception" and len(args) == 1:
        return perception_block(reports, args[0])
    if kind == "times" and not args:
        return times_block(reports)
    if kind == "table" and len(args) >= 2:
        return table_block(reports, args[0], " ".join(args[1:]))
    raise ReadmeError(f"unknown block `{spec}`: the kinds are `avg SIM`, `verdicts`, `drops`, `perception SIM`, `times` and `table FILE HEADING`")


def regenerate(text: str, reports: Reports, where: str = "README") -> str:
    """`text` with every generated block filled again from the report files."""
    out, spec, start = [], None, 0
    for number, line in enumerate(text.splitlines(), start=1):
        begin = BEGIN.match(line.strip())
        if spec is None:
            out.append(line)
            if begin:
                spec, start = begin["spec"], number
            elif line.strip() == END:
                raise ReadmeError(f"{where}:{number}: `{END}` without a block open")
            continue
        if begin:
            raise ReadmeError(f"{where}:{number}: a block opened inside the block of line {start}")
        if line.strip() == END:
            try:
                out += block(spec, reports)
            except ReadmeError as e:
                raise ReadmeError(f"{where}:{start}: {e}") from None
            out.append(line)
            spec = None
    if spec is not None:
        raise ReadmeError(f"{where}:{start}: the block `{spec}` is never closed (`{END}`)")
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def blocks(text: str) -> list[str]:
    return [m["spec"] for m in (BEGIN.match(line.strip()) for line in text.splitlines()) if m]


def stale_blocks(readme: Path) -> list[str]:
    """The specs of the blocks whose content differs from what the report files beside it give."""
    text = readme.read_text()
    fresh = regenerate(text, Reports(readme.parent), str(readme))
    if fresh == text:
        return []
    old, new = _block_bodies(text), _block_bodies(fresh)
    return [spec for (spec, body), (_, want) in zip(old, new) if body != want]


def _block_bodies(text: str) -> list[tuple[str, list[str]]]:
    out, spec, body = [], None, []
    for line in text.splitlines():
        begin = BEGIN.match(line.strip())
        if begin:
            spec, body = begin["spec"], []
        elif line.strip() == END and spec is not None:
            out.append((spec, body))
            spec = None
        elif spec is not None:
            body.append(line)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--root", type=Path, default=None, help="the checkout whose results/ to read (default: this one)")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block is stale")
    args = parser.parse_args(argv)
    layout = Layout(args.preset) if args.root is None else Layout(args.preset, args.root)
    readme = layout.preset_results() / "README.md"
    if not readme.exists():
        print(f"{readme} does not exist", file=sys.stderr)
        return 2
    try:
        if args.check:
            stale = stale_blocks(readme)
            for spec in stale:
                print(f"{readme}: the block `{spec}` is not what its files give: run repro/results_readme.py",
                      file=sys.stderr)
            return 1 if stale else 0
        text = readme.read_text()
        fresh = regenerate(text, Reports(readme.parent), str(readme))
        if fresh != text:
            write_text_atomic(readme, fresh)
        print(f"{readme}: {len(blocks(text))} block(s), {'rewritten' if fresh != text else 'already current'}")
    except ReadmeError as e:
        print(e, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
