"""`srg report`: Table 1, its comparison with the paper, plots and claim checks, computed from
results/<preset>/<sim>/episodes.csv alone.

    srg report --preset cpu --sim mujoco

Cells (task, variant, metric, exposure): TSR = successful episodes / episodes; GSR = sum of
successful grasps / sum of grasp attempts (the paper's formula); each with its count and a
Wilson 95% interval at the cell's effective sample size: for TSR its episodes; for GSR its
attempts as they come, in episodes (`clustered_n_eff`: an episode's attempts are one cluster,
not independent draws). AVG is the mean of the ten exposures (missing unless all ten are
there); its interval is the Wilson interval of that mean at Kish's effective sample size
J² / Σ 1/n_i over the J exposures: the pooled counts' interval when every exposure has the
same n (TSR), and centred on the AVG when they differ (GSR), where the pooled counts' interval
need not contain it. A cell with no episodes is missing ("—"), never zero; so is a GSR with no
attempt. Rows of models trained in another simulator (cross-sim) are left to their own report.

Writes table1.md, table1.csv (the paper's layout, percent), table1_cells.csv (every cell with
n and interval), table1.tex, table1_vs_paper.md, plots/<task>.png and claims.md, each to a
temporary file renamed into place.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

from srg.camera import EXPOSURES_MS
from srg.files import atomic_path, write_text_atomic
from srg.layout import SOURCE_ROOT, Layout
from srg.store import StoreError, duplicate_cells, read_rows

METRICS = ("TSR", "GSR")
PAPER_TABLE = SOURCE_ROOT / "repro" / "paper_table1.csv"
Z95 = 1.959963984540054


# ------------------------------------------------------------------------------ statistics


def wilson(k: float, n: float, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials (n > 0)."""
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def newcombe_difference(k1: float, n1: float, k2: float, n2: float) -> tuple[float, float, float]:
    """p1 - p2 and Newcombe's hybrid score 95% interval for it (independent samples; the
    sweep's paired trials make it conservative)."""
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson(k1, n1)
    l2, u2 = wilson(k2, n2)
    d = p1 - p2
    return d, d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2), d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)


def clustered_n_eff(k: float, n: float, sum_s2: float, sum_as: float, sum_a2: float) -> float:
    """The effective number of grasp attempts behind a GSR of k successes in n attempts that
    come in episodes (a_i attempts, s_i successes in episode i; the sums are Σ s_i², Σ a_i s_i,
    Σ a_i²). Attempts of one episode are not independent: a policy that misses a grasp tends to
    miss the re-grasp. The ratio's cluster-robust (linearisation) variance
    v = Σ_i (s_i − R a_i)² / n², R = k / n, read as a sample size R(1 − R) / v: exactly n when
    every episode makes one attempt, less when the attempts cluster; never more than n, and n
    where v is 0 (R is 0 or 1, or every episode has the same rate)."""
    R = k / n
    v = (sum_s2 - 2 * R * sum_as + R * R * sum_a2) / (n * n)
    if v <= 1e-12 or R <= 0 or R >= 1:
        return float(n)
    return min(float(n), R * (1 - R) / v)


@dataclass(frozen=True)
class Cell:
    k: float  # successes (episodes or grasps), pooled over the exposures of an AVG
    n: float  # trials (episodes or grasp attempts), likewise
    value: float | None = None  # overrides k / n (AVG: the mean of the ten exposures)
    n_eff: float | None = None  # the sample size the interval uses, when it is not n (GSR, AVG)

    @classmethod
    def mean_of(cls, cells: list["Cell"]) -> "Cell":
        """The equally weighted mean of several cells' rates (AVG), with Kish's effective
        sample size J² / Σ 1/n_eff_i for its interval."""
        return cls(sum(c.k for c in cells), sum(c.n for c in cells), value=sum(c.rate for c in cells) / len(cells),
                   n_eff=len(cells) ** 2 / sum(1 / c.effective[1] for c in cells))

    @property
    def rate(self) -> float:
        return self.value if self.value is not None else self.k / self.n

    @property
    def effective(self) -> tuple[float, float]:
        """(successes, trials) that the interval is computed from: rate × n_eff and n_eff."""
        n = self.n if self.n_eff is None else self.n_eff
        return self.rate * n, n

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(*self.effective)


@dataclass
class _Counts:
    """One (task, variant, exposure)'s episodes: successes, and the grasp sums that
    `clustered_n_eff` takes (Σ s, Σ a, Σ s², Σ a s, Σ a² over episodes)."""
    successes: int = 0
    episodes: int = 0
    grasps: list[int] = field(default_factory=lambda: [0] * 5)

    def add(self, success: int, attempts: int, grasped: int) -> None:
        self.successes += success
        self.episodes += 1
        for i, x in enumerate((grasped, attempts, grasped * grasped, attempts * grasped, attempts * attempts)):
            self.grasps[i] += x


def difference(a: Cell, b: Cell) -> tuple[float, float, float]:
    """a's rate minus b's, and its Newcombe interval from the two intervals the table shows
    (each cell at its effective sample size)."""
    _, lo, hi = newcombe_difference(*a.effective, *b.effective)
    return a.rate - b.rate, lo, hi  # the table's own difference, not newcombe's p1 - p2 re-rounded


class Table:
    """Cells of one (preset, sim): `get(task, variant, metric, exposure)` -> Cell or None;
    exposure "AVG" for the row mean."""

    def __init__(self, rows: list[dict], preset: str, sim: str):
        self.preset, self.sim = preset, sim
        rows = [r for r in rows if r["preset"] == preset and r["sim"] == sim and r["train_sim"] == sim]
        self.n_rows = len(rows)
        counts: dict[tuple, _Counts] = {}  # (task, variant, exposure) ->
        self.end_reasons: dict[tuple[str, str], dict[str, int]] = {}  # (task, variant) -> reason -> episodes
        for r in rows:
            reasons = self.end_reasons.setdefault((r["task"], r["variant"]), {})
            reasons[r["end_reason"]] = reasons.get(r["end_reason"], 0) + 1
            key = (r["task"], r["variant"], float(r["exposure_ms"]))
            counts.setdefault(key, _Counts()).add(int(r["tsr"]), int(r["grasp_attempts"]), int(r["grasp_successes"]))
        self.grasps = {key: c.grasps for key, c in counts.items()}  # the per-episode sums, for pooled GSR
        self.cells: dict[tuple, Cell] = {}
        for (task, variant, t), c in counts.items():
            self.cells[(task, variant, "TSR", t)] = Cell(c.successes, c.episodes)
            if c.grasps[1] > 0:
                self.cells[(task, variant, "GSR", t)] = Cell(*c.grasps[:2], n_eff=clustered_n_eff(*c.grasps))
        self.tasks = sorted({k[0] for k in counts})
        self.variants = sorted({k[1] for k in counts})
        for task in self.tasks:
            for variant in self.variants:
                for metric in METRICS:
                    row = [self.cells.get((task, variant, metric, float(t))) for t in EXPOSURES_MS]
                    if all(c is not None for c in row):
                        self.cells[(task, variant, metric, "AVG")] = Cell.mean_of(row)

    def get(self, task: str, variant: str, metric: str, exposure) -> Cell | None:
        return self.cells.get((task, variant, metric, exposure if exposure == "AVG" else float(exposure)))

    def pooled(self, task: str, variant: str, metric: str, exposures) -> Cell | None:
        """Counts pooled over several exposures (all must be present); a pooled GSR keeps its
        episodes as clusters."""
        cells = [self.get(task, variant, metric, t) for t in exposures]
        if any(c is None for c in cells):
            return None
        if metric == "GSR":
            sums = [sum(x) for x in zip(*(self.grasps[(task, variant, float(t))] for t in exposures))]
            return Cell(sums[0], sums[1], n_eff=clustered_n_eff(*sums))
        return Cell(sum(c.k for c in cells), sum(c.n for c in cells))


# --------------------------------------------------------------------------------- layout


def _names():
    from srg.tasks import TASKS
    from srg.variants import PAPER_ORDER, VARIANTS

    def task_name(t):
        return TASKS.get(t).display_name if t in TASKS else t

    def variant_name(v):
        return VARIANTS.get(v).display_name if v in VARIANTS else v

    return task_name, variant_name, PAPER_ORDER


def ordered_variants(table: Table) -> list[str]:
    """The paper's five in its order, then any other variant with results, by name."""
    from srg.variants import in_paper_order

    return in_paper_order(table.variants)


COLUMNS = [f"{t:g}" for t in EXPOSURES_MS] + ["AVG"]


def _pct(c: Cell | None, digits: int = 0) -> str:
    return "—" if c is None else f"{100 * c.rate:.{digits}f}"


_write = write_text_atomic


def _header(table: Table, preset_obj) -> str:
    n = sorted({int(c.n) for (_, _, m, t), c in table.cells.items() if m == "TSR" and t != "AVG"})
    n_text = f"{n[0]}" if len(n) == 1 else f"{n[0]}–{n[-1]}" if n else "0"
    lines = [f"Preset `{table.preset}`, simulator `{table.sim}`: {preset_obj.description if preset_obj else ''}",
             "",
             f"{table.n_rows} episodes; n = {n_text} episodes per TSR cell. Values in %; AVG is the mean of the ten "
             "exposures with its 95% Wilson interval at the effective sample size n_eff = 10² / Σ 1/n_i (the "
             "pooled counts' interval when every exposure has the same n); a GSR's interval treats the attempts of one "
             "episode as one cluster (`clustered_n_eff`); — marks a cell with no episodes (or, "
             "for GSR, no grasp attempt). Every cell's n and interval: `table1_cells.csv`."]
    if table.preset == "smoke":
        lines += ["", "**Smoke preset: these numbers mean nothing.** They prove that the pipeline runs end to end."]
    return "\n".join(lines)


def table_markdown(table: Table, preset_obj=None) -> str:
    task_name, variant_name, _ = _names()
    out = [f"# Table 1 — TSR and GSR across exposures ({table.sim})", "", _header(table, preset_obj), "",
           "| Task | Model | Metric | " + " | ".join(f"{c} ms" if c != "AVG" else c for c in COLUMNS) + " |",
           "|" + "---|" * (3 + len(COLUMNS))]
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                cells = [_pct(table.get(task, v, m, t)) for t in EXPOSURES_MS]
                avg = table.get(task, v, m, "AVG")
                avg_text = "—" if avg is None else f"{100 * avg.rate:.0f} [{100 * avg.interval[0]:.0f}–{100 * avg.interval[1]:.0f}]"
                out.append(f"| {task_name(task)} | {variant_name(v)} | {m} | " + " | ".join(cells) + f" | {avg_text} |")
    return "\n".join(out) + "\n\n" + end_reasons_markdown(table)


def end_reasons_markdown(table: Table) -> str:
    from srg.tasks import END_REASONS

    task_name, variant_name, _ = _names()
    seen = {reason for counts in table.end_reasons.values() for reason in counts}
    reasons = [r for r in END_REASONS if r in seen] + sorted(seen - set(END_REASONS))
    out = ["## How the episodes ended", "", "Episodes of each model over all its exposures, by end reason.", "",
           "| Task | Model | episodes | " + " | ".join(reasons) + " |", "|" + "---|" * (3 + len(reasons))]
    for task in table.tasks:
        for v in ordered_variants(table):
            counts = table.end_reasons.get((task, v))
            if counts:
                out.append(f"| {task_name(task)} | {variant_name(v)} | {sum(counts.values())} | "
                           + " | ".join(str(counts.get(r, 0)) for r in reasons) + " |")
    return "\n".join(out) + "\n"


def table_csv(table: Table) -> str:
    task_name, variant_name, _ = _names()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["task", "model", "metric"] + COLUMNS)
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                w.writerow([task_name(task), variant_name(v), m]
                           + [_pct(table.get(task, v, m, t), 1).replace("—", "") for t in list(EXPOSURES_MS) + ["AVG"]])
    return buf.getvalue()


def cells_csv(table: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["task", "variant", "metric", "exposure_ms", "rate", "successes", "trials", "wilson_low", "wilson_high",
                "n_eff"])  # n_eff: the sample size the interval is computed at
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                for t in list(EXPOSURES_MS) + ["AVG"]:
                    c = table.get(task, v, m, t)
                    if c is None:
                        w.writerow([task, v, m, t if t == "AVG" else f"{t:g}", "", "", "", "", "", ""])
                        continue
                    lo, hi = c.interval
                    w.writerow([task, v, m, t if t == "AVG" else f"{t:g}", f"{c.rate:.4f}", int(c.k), int(c.n),
                                f"{lo:.4f}", f"{hi:.4f}", f"{c.effective[1]:.2f}"])
    return buf.getvalue()


def table_tex(table: Table, preset_obj=None) -> str:
    task_name, variant_name, _ = _names()
    variants = ordered_variants(table)
    lines = [r"\begin{table*}[t]", r"\centering", r"\small",
             r"\begin{tabular}{lll" + "r" * len(COLUMNS) + "}", r"\toprule",
             r"Task & Model & Metric & " + " & ".join(COLUMNS) + r" \\", r"\midrule"]
    for i, task in enumerate(table.tasks):
        for j, v in enumerate(variants):
            for k, m in enumerate(METRICS):
                first = (r"\multirow{%d}{*}{%s}" % (2 * len(variants), task_name(task))) if j == 0 and k == 0 else ""
                model = (r"\multirow{2}{*}{%s}" % variant_name(v).replace("+", r"+")) if k == 0 else ""
                cells = [_pct(table.get(task, v, m, t)).replace("—", "--") for t in list(EXPOSURES_MS) + ["AVG"]]
                lines.append(f"{first} & {model} & {m} & " + " & ".join(cells) + r" \\")
        lines.append(r"\bottomrule" if i == len(table.tasks) - 1 else r"\midrule")
    caption = (f"TSR and GSR (\\%) across exposure (ms), preset \\texttt{{{table.preset}}}, simulator "
               f"\\texttt{{{table.sim}}}, regenerated from episodes.csv. AVG is the mean over the ten exposures.")
    if table.preset == "smoke":
        caption += " Smoke preset: the numbers mean nothing."
    lines += [r"\end{tabular}", r"\caption{" + caption + "}", r"\end{table*}"]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------- paper


def read_paper_table(path: Path = PAPER_TABLE) -> dict[tuple[str, str, str], dict[str, float]]:
    """(task display name, model display name, metric) -> {column: percent}."""
    with open(path, newline="") as f:
        return {(r["task"], r["model"], r["metric"]): {c: float(r[c]) for c in COLUMNS} for r in csv.DictReader(f)}


def vs_paper_markdown(table: Table, paper: dict) -> str:
    task_name, variant_name, _ = _names()
    out = [f"# Table 1 against the paper ({table.preset}, {table.sim})", "",
           "Each cell: ours / paper (ours − paper), in %. The paper ran a real robot with 100–150 trials per "
           "exposure; this is a simulated reproduction, so the comparison is of shapes and orderings, not of "
           "exact values.", "",
           "| Task | Model | Metric | " + " | ".join(COLUMNS) + " |", "|" + "---|" * (3 + len(COLUMNS))]
    for task in table.tasks:
        for v in ordered_variants(table):
            for m in METRICS:
                ref = paper.get((task_name(task), variant_name(v), m))
                cells = []
                for col, t in zip(COLUMNS, list(EXPOSURES_MS) + ["AVG"]):
                    c = table.get(task, v, m, t)
                    ours = None if c is None else 100 * c.rate
                    theirs = None if ref is None else ref[col]
                    if ours is None and theirs is None:
                        cells.append("—")
                    elif theirs is None:
                        cells.append(f"{ours:.0f} / —")
                    elif ours is None:
                        cells.append(f"— / {theirs:.0f}")
                    else:
                        cells.append(f"{ours:.0f} / {theirs:.0f} ({ours - theirs:+.0f})")
                out.append(f"| {task_name(task)} | {variant_name(v)} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------- plots


def plot_task(table: Table, task: str, paper: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task_name, variant_name, _ = _names()
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 4), sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, m in zip(axes, METRICS):
        for i, v in enumerate(ordered_variants(table)):
            color = colors[i % len(colors)]
            pts = [(t, table.get(task, v, m, t)) for t in EXPOSURES_MS]
            pts = [(t, c) for t, c in pts if c is not None]
            if pts:
                xs = [t for t, _ in pts]
                ax.plot(xs, [100 * c.rate for _, c in pts], "o-", color=color, label=variant_name(v), lw=1.8, ms=4)
                ax.fill_between(xs, [100 * c.interval[0] for _, c in pts], [100 * c.interval[1] for _, c in pts],
                                color=color, alpha=0.12, lw=0)
            ref = paper.get((task_name(task), variant_name(v), m))
            if ref is not None:
                ax.plot(list(EXPOSURES_MS), [ref[f"{t:g}"] for t in EXPOSURES_MS], "--", color=color, lw=1, alpha=0.8)
        ax.set_title(f"{task_name(task)} — {m} ({table.sim}, preset {table.preset})")
        ax.set_xlabel("exposure (ms)")
        # 160 and 170 ms sit 10 ms apart on a 10-170 axis: rotated labels keep them apart
        ax.set_xticks(list(EXPOSURES_MS), [f"{t:g}" for t in EXPOSURES_MS], rotation=45)
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate (%)")
    axes[1].plot([], [], "k--", lw=1, label="paper (dashed)")
    # outside the axes, where it hides no curve
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------- claims


def claims_markdown(table: Table, claims) -> str:
    out = [f"# The paper's claims about Table 1, checked ({table.preset}, {table.sim})", "",
           "Each claim is a check in `srg/claims.py`. Verdicts: **holds** (the 95% interval supports it), "
           "**fails** (the interval contradicts it), **inconclusive** (the intervals overlap), **not evaluated** "
           "(its task or variants have no complete results here).", ""]
    if table.preset == "smoke":
        out += ["**Smoke preset: these verdicts mean nothing.**", ""]
    out += ["| # | Claim (paper) | Verdict | Numbers |", "|---|---|---|---|"]
    for i, claim in enumerate(claims, 1):
        verdict, numbers = claim.check(table)
        out.append(f"| {i} | {claim.text} | **{verdict}** | {numbers} |")
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------------- main


def report(preset: str, sim: str, episodes: Path | None = None, preset_obj=None, layout: Layout | None = None) -> dict:
    from srg.claims import CLAIMS

    layout = layout or Layout(preset)
    episodes = Path(episodes or layout.episodes(sim))
    if not episodes.exists():
        raise FileNotFoundError(f"no episodes at {episodes}; run `srg eval --preset {preset} --sim {sim}` first")
    rows = read_rows(episodes)
    duplicates = duplicate_cells(rows)
    if duplicates:
        shown = "; ".join(f"{'/'.join(map(str, k[:5]))} at {k[5]:g} ms, trial {k[6]}: {n} rows"
                          for k, n in list(duplicates.items())[:10])
        raise StoreError(f"{episodes}: {len(duplicates)} cell(s) hold more than one row ({shown}); a table needs "
                         "one row per cell")
    table = Table(rows, preset, sim)
    if table.n_rows == 0:
        raise FileNotFoundError(f"{episodes} has no rows for preset {preset!r} in {sim!r}")
    out = episodes.parent
    paper = read_paper_table()
    _write(out / "table1.md", table_markdown(table, preset_obj))
    _write(out / "table1.csv", table_csv(table))
    _write(out / "table1_cells.csv", cells_csv(table))
    _write(out / "table1.tex", table_tex(table, preset_obj))
    _write(out / "table1_vs_paper.md", vs_paper_markdown(table, paper))
    plots = []
    for task in table.tasks:
        plot_task(table, task, paper, out / "plots" / f"{task}.png")
        plots.append(str(out / "plots" / f"{task}.png"))
    claims = CLAIMS
    _write(out / "claims.md", claims_markdown(table, claims))
    avg = {f"{task}/{v}/{m}": round(100 * c.rate, 1) for task in table.tasks for v in ordered_variants(table)
           for m in METRICS if (c := table.get(task, v, m, "AVG")) is not None}
    return {"preset": preset, "sim": sim, "episodes": table.n_rows, "table": str(out / "table1.md"),
            "plots": plots, "claims": str(out / "claims.md"), "avg": avg,
            "verdicts": [c.check(table)[0] for c in claims]}
