"""`srg report` of one simulator: Table 1, its comparison with the paper, plots and claim checks, computed from
results/<preset>/<sim>/episodes.csv alone.

    srg report --preset cpu --sim mujoco [--split test|val]

A table is made of one split's rows (test by default; val's report goes to val/) and of one
measurement protocol. Cells (task, variant, metric, exposure): TSR = successful episodes /
episodes; GSR = sum of successful grasps / sum of grasp attempts (the paper's formula), and
beside it the per-trial GSR (episodes with a successful grasp / episodes with an attempt) and
closes on air per episode. A model's training seeds are pooled. A cell of one exposure and one
seed has Wilson's 95% interval at its episodes (TSR) or at its attempts' clustered effective
size (GSR, `clustered_n_eff`: an episode's attempts are one cluster). AVG (the mean of the ten
exposures, missing unless all ten are there), cells pooled over exposures or seeds, and the
differences the claims use have the trial-clustered intervals of `srg.stats`: every variant
and exposure runs on the same trials, so the trial is what is resampled, and the training seed
above it. A cell with no episodes is missing ("—"), never zero; so is a GSR with no attempt.
Rows of models trained in another simulator (cross-sim) are left to their own report.

Writes table1.md (with each training seed's AVG where a model has several, the grasp detail,
end reasons and, per model, the commits and models its rows came from), table1.csv (the
paper's layout, percent), table1_cells.csv (every cell with n, interval and seeds),
table1_seeds.csv (every training seed's AVG), table1.tex, table1_vs_paper.md (cell by cell,
then whether the curves and the models' ranking follow the paper's: Pearson r and MMRV),
plots/<task>.png (a panel per model and metric, against the paper's),
plots/perception_<task>.png (the perception models' held-out curves, where `srg perception
eval` wrote them) and claims.md, each to a temporary file renamed into place.

Any number of trials, training seeds and exposures makes a report: a statistic the rows cannot
give (an interval from one trial, a correlation of flat rates, the peak of a flat curve) is
written as undefined, its reason in a footnote (`srg.undefined`), and an empty CSV field.
"""

from __future__ import annotations

from pathlib import Path

from srg.claims import CLAIMS
from srg.context import RunContext
from srg.files import write_text_atomic
from srg.report.paper import read_paper_table, vs_paper_markdown
from srg.report.plots import plot_perception, plot_task
from srg.report.render import (cells_csv, claims_markdown, perception_markdown, seeds_csv, table_csv, table_markdown,
                               table_tex)
from srg.report.table import AVG, METRICS, Table, ordered_variants, percent
from srg.store import read_rows
from srg.undefined import finite_or_none, with_footnotes

_write = write_text_atomic


def report(ctx: RunContext, sim: str, episodes: Path | None = None) -> dict:
    """The report of the context's split in `sim`, from `episodes` (default: the layout's
    episodes file of `sim`), written beside it."""
    preset, description, layout, split = ctx.preset.name, ctx.preset.description, ctx.layout, ctx.split
    out = (Path(episodes).parent / ("val" if split == "val" else "")) if episodes else layout.report(sim, split)
    episodes = Path(episodes or layout.episodes(sim))
    if not episodes.exists():
        raise FileNotFoundError(f"no episodes at {episodes}; run `srg eval --preset {preset} --sim {sim}` first")
    every_row = read_rows(episodes)  # every row valid: in range, registered, one row and one model per cell
    rows = [r for r in every_row if r["split"] == split]
    table = Table(rows, preset, sim)
    if table.n_rows == 0:
        own = [r for r in every_row if r["preset"] == preset and r["sim"] == sim]
        present = sorted({r["split"] for r in own if r["train_sim"] == sim})
        elsewhere = sorted({r["train_sim"] for r in own if r["train_sim"] != sim and r["split"] == split})
        hint = (f"; it holds {', '.join(present)} rows (`srg report --split {present[0]}`)" if present
                else f"; it holds only rows of models trained in {', '.join(elsewhere)} (`srg report --crosssim`)"
                if elsewhere else "")
        raise FileNotFoundError(f"{episodes} has no {split} rows for preset {preset!r} in {sim!r}{hint}")
    paper = read_paper_table()
    _write(out / "table1.csv", table_csv(table))
    _write(out / "table1_cells.csv", cells_csv(table))
    _write(out / "table1_seeds.csv", seeds_csv(table))
    _write(out / "table1.tex", table_tex(table))
    _write(out / "table1_vs_paper.md", with_footnotes(vs_paper_markdown(table, paper)))
    plots, perceived = [], []
    for task in table.tasks:
        plot_task(table, task, paper, out / "plots" / f"{task}.png")
        plots.append(str(out / "plots" / f"{task}.png"))
        found = {kind: layout.perception_results(sim, task, kind) for kind in ("depth", "grasp")}
        if any(p.exists() for p in found.values()):
            plot_perception(sim, preset, task, *(p if p.exists() else None for p in found.values()),
                            out / "plots" / f"perception_{task}.png")
            plots.append(str(out / "plots" / f"perception_{task}.png"))
            perceived.append(task)
    _write(out / "table1.md", with_footnotes(table_markdown(table, description) + perception_markdown(perceived)))
    claims = CLAIMS
    _write(out / "claims.md", with_footnotes(claims_markdown(table, claims)))
    avg = {f"{task}/{v}/{m}": float(percent(c.rate, 1)) for task in table.tasks for v in ordered_variants(table)
           for m in METRICS if (c := table.get(task, v, m, AVG)) is not None}
    return finite_or_none({"preset": preset, "sim": sim, "split": split, "episodes": table.n_rows,
                           "table": str(out / "table1.md"), "plots": plots, "claims": str(out / "claims.md"),
                           "avg": avg, "verdicts": [c.check(table)[0] for c in claims]})
