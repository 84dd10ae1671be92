"""The convergence study (issue 58): how far the cpu preset's policies are from what they can
learn, and which trunk buys the most validation success for the same CPU-hours.

    python repro/convergence.py plan    --root DIR [--hours 30]   # measure the steps, write the plan
    python repro/convergence.py run     --root DIR                # train and evaluate (resumes)
    python repro/convergence.py collect --root DIR                # copy the results into results/checks/convergence/

PickBig in MuJoCo, DP and the full model, on validation seeds only. Each configuration (a
trunk: resnet18 at full width, and a narrower one) gets the same CPU-hours per training; its
step ladder doubles from 1000 steps up to what those hours buy at the step time measured by
`plan` on the machine the study starts on (two trainings side by side on one core each, as the
study trains them). Every rung's checkpoint is evaluated as soon as it is written, with EMA
weights, at 10, 100 and 170 ms x 20 validation trials. The trainings advance a rung at a time,
the one with the fewest CPU-hours first, so that wherever the study stops (a session ends, a
machine is lost) every configuration has had about the same compute. The learning rate follows one cosine over
the whole budget, so a rung short of the budget is evaluated before its schedule has annealed:
a preset that trains only that many steps, annealing there, should do at least as well.

When the first training of every configuration is done, the configuration with the higher val
TSR at its budget (DP and full averaged; a tie goes to the cheaper) trains a second seed of both
variants. The study's root holds the demos and perception models (`srg pipeline perception`,
run first by `run`), the runs and the rows; `collect` writes what is committed. Each training's
config.json records every machine it trained on (its `segments`), and `collect` says where a
training changed CPU kind.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

SOURCE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(SOURCE))

TASK, SIM, VARIANTS = "pickbig", "mujoco", ("dp", "full")
EXPOSURES = (10.0, 100.0, 170.0)
TRIALS = 20
FIRST_RUNG = 1000
WIDER, NARROW_WIDTHS = 1.0, (0.5, 0.25)
BASE_PRESET = "cpu"
# the whole study's share of the 2-core machine's hours that is not training: the demos and
# perception models (measured ~1 h), and every rung's evaluation (60 episodes, ~4 s each on a core)
OVERHEAD_HOURS = 3.0
RESULTS = SOURCE / "results" / "checks" / "convergence"


def config_name(width: float) -> str:
    return f"conv-resnet18-w{int(round(width * 100)):03d}"


def study_preset(plan: dict, config: str, variant: str):
    """The cpu preset with this configuration's trunk, its variant's budget in steps, and
    checkpoints at every rung (the rungs are multiples of the checkpoint interval)."""
    from srg.presets import PRESETS

    base = PRESETS.get(BASE_PRESET)
    c = plan["configs"][config]
    policy = dataclasses.replace(base.policy, backbone_width=c["width"], steps=c["steps"][variant],
                                 precision=plan["precision"], train_seeds=1, train_seeds_of={})
    return dataclasses.replace(base, name=config, policy=policy, extends=BASE_PRESET)


def ladder(steps: int) -> list[int]:
    """1000, 2000, 4000, ... below `steps`, then `steps` itself."""
    rungs, r = [], FIRST_RUNG
    while r < steps:
        rungs.append(r)
        r *= 2
    return rungs + [steps]


# ------------------------------------------------------------------------------- plan
def _time_steps(config_width: float, variant: str, demos: str, out: str, steps: int, precision: str, queue) -> None:
    """One spawn process: `srg train`'s loop on one thread; its median step seconds (steps 2..)."""
    import torch

    from srg.context import RunContext
    from srg.presets import PRESETS
    from srg.train import train_policy
    from srg.variants import VARIANTS as REGISTRY

    torch.set_num_threads(1)
    base = PRESETS.get(BASE_PRESET)
    preset = dataclasses.replace(base, policy=dataclasses.replace(base.policy, backbone_width=config_width,
                                                                   precision=precision))
    train_policy(TASK, SIM, REGISTRY.get(variant), RunContext.of(preset, device="cpu"), out=Path(out),
                 demo_dir=Path(demos), progress=False, stop_after=steps)
    with open(Path(out) / "train_log.csv", newline="") as f:
        seconds = [preset.policy.batch / float(r["samples_per_s"]) for r in list(csv.DictReader(f))[2:]]
    seconds.sort()
    queue.put((variant, seconds[len(seconds) // 2]))


def measure_steps(demos: Path, width: float, precision: str, steps: int = 10) -> dict:
    """DP and full side by side, one core each (as the study trains them): each one's median
    step seconds, with the host's CPU steal over the measurement."""
    import multiprocessing as mp
    import tempfile

    from srg.bench import _steal_share, cpu_steal

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    with tempfile.TemporaryDirectory() as tmp:
        before = cpu_steal()
        procs = [ctx.Process(target=_time_steps, args=(width, v, str(demos), f"{tmp}/{v}", steps, precision, queue))
                 for v in VARIANTS]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
            if p.exitcode:
                raise RuntimeError(f"timing a step at width {width} exited with {p.exitcode}")
        steal = _steal_share(before, cpu_steal())
    seconds = dict(queue.get() for _ in procs)
    return {"step_seconds": {v: round(seconds[v], 3) for v in VARIANTS}, "cpu_steal": steal}


def plan(root: Path, hours: float, overhead_hours: float = OVERHEAD_HOURS) -> dict:
    """Measure the step of each trunk here and set the ladder: every training gets the same
    core-hours, (2 x hours - overhead) / trainings, with six trainings (four, then the winner's
    second seed of both variants)."""
    from srg.device import cpu_kind, resolve_precision
    from srg.layout import Layout
    from srg.provenance import git_commit, machine

    path = root / "convergence_plan.json"
    if path.exists():
        return json.loads(path.read_text())
    demos = Layout(BASE_PRESET, root).demos(SIM, TASK)
    precision = resolve_precision("auto")
    timings = {w: measure_steps(demos, w, precision) for w in (WIDER, *NARROW_WIDTHS)}
    # the narrow trunk: the widest whose DP steps are at least 4x the full width's for the same
    # time (the 4-16x), else the narrowest
    ratio = {w: timings[WIDER]["step_seconds"]["dp"] / timings[w]["step_seconds"]["dp"] for w in NARROW_WIDTHS}
    narrow = next((w for w in NARROW_WIDTHS if ratio[w] >= 4), NARROW_WIDTHS[-1])
    trainings = 6
    core_hours = (2 * hours - overhead_hours * 2) / trainings
    unit = max(1, FIRST_RUNG // 4)  # budgets in whole quarters of the first rung
    configs = {}
    for w in (WIDER, narrow):
        steps = {v: max(FIRST_RUNG, int(core_hours * 3600 / timings[w]["step_seconds"][v]) // unit * unit)
                 for v in VARIANTS}
        configs[config_name(w)] = {"width": w, "steps": steps, "ladders": {v: ladder(s) for v, s in steps.items()},
                                   "step_seconds": timings[w]["step_seconds"]}
    result = {"task": TASK, "sim": SIM, "variants": list(VARIANTS), "exposures_ms": list(EXPOSURES), "trials": TRIALS,
              "split": "val", "hours": hours, "core_hours_per_training": round(core_hours, 2),
              "precision": precision, "cpu": cpu_kind(), "machine": machine(), "git_commit": git_commit(),
              "measured": {str(w): t for w, t in timings.items()},
              "narrow_over_full_steps_dp": {str(w): round(r, 2) for w, r in ratio.items()},
              "configs": configs, "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    from srg.files import write_json_atomic

    write_json_atomic(path, result)
    return result


# -------------------------------------------------------------------------------- run
def rung_rows(root: Path, config: str, variant: str, seed: int, rung: int) -> Path:
    return root / "results" / config / SIM / "rungs" / f"{variant}-seed{seed}-step{rung}.csv"


def run_job(root: Path, config: str, variant: str, seed: int, until: int | None = None) -> None:
    """One training of the study, rung by rung up to `until` (all its ladder when None): train to
    the rung (resuming), keep its checkpoint, evaluate it on the val seeds (on this one core)."""
    import torch

    from srg.context import RunContext
    from srg.eval import sweep
    from srg.layout import Layout
    from srg.train import train_policy, trained_steps
    from srg.variants import VARIANTS as REGISTRY

    torch.set_num_threads(1)
    the_plan = json.loads((root / "convergence_plan.json").read_text())
    preset = study_preset(the_plan, config, variant)
    layout = Layout(config, root)
    ctx = RunContext(preset, layout, device="cpu", split="val")
    _share_inputs(root, config)
    run_dir = layout.policy_run(SIM, TASK, variant, seed)
    for rung in the_plan["configs"][config]["ladders"][variant]:
        if until is not None and rung > until:
            break
        if trained_steps(run_dir) < rung:
            train_policy(TASK, SIM, REGISTRY.get(variant), ctx, seed=seed, resume=(run_dir / "checkpoint.pt").exists(),
                         stop_after=rung, demo_dir=Layout(BASE_PRESET, root).demos(SIM, TASK), progress=False)
        kept = run_dir / f"checkpoint-{rung}.pt"
        if not kept.exists() and trained_steps(run_dir) == rung:
            os.link(run_dir / "checkpoint.pt", kept)  # the rung's weights, for evaluating again later
        if val_tsr(root, config, variant, seed, rung) is not None:
            if not kept.exists() or _rows_model(root, config, variant, seed, rung) == _model(kept, variant, layout):
                continue  # evaluated (the sweep would compare its rows with the newer checkpoint's hash)
            # the weights that made these rows are gone with their machine, and this training, made
            # again, has other weights at this rung: its rows are set aside, the rung evaluated anew
            stale = rung_rows(root, config, variant, seed, rung)
            stale.rename(stale.with_suffix(f".of-{_rows_model(root, config, variant, seed, rung)}.csv"))
        if trained_steps(run_dir) != rung:
            raise SystemExit(f"{run_dir} is at step {trained_steps(run_dir)}, past rung {rung} whose evaluation is not "
                             f"complete; evaluate {kept} (srg eval with it as the checkpoint) or retrain")
        summary = sweep(TASK, SIM, variant, ctx, exposures=list(EXPOSURES), trials=TRIALS, workers=1,
                        out=rung_rows(root, config, variant, seed, rung), progress=False, allow_partial=True,
                        train_seed=seed)
        print(json.dumps({"job": f"{config}/{variant}/seed{seed}", "rung": rung, "ran": summary["ran"],
                          "tsr_of_ran": summary.get("tsr_of_ran"), "time": time.strftime("%H:%M:%S")}), flush=True)


def _rows_model(root: Path, config: str, variant: str, seed: int, rung: int) -> str:
    with open(rung_rows(root, config, variant, seed, rung), newline="") as f:
        return next(csv.DictReader(f))["checkpoint"].split("+")[0]


def _model(checkpoint: Path, variant: str, layout) -> str:
    from srg.store import model_hash
    from srg.variants import VARIANTS as REGISTRY

    return model_hash(checkpoint, REGISTRY.get(variant), layout.perception(SIM, TASK))


def _share_inputs(root: Path, config: str) -> None:
    """The configuration reads the cpu preset's perception models (one demo set, one perception
    for the whole study)."""
    from srg.layout import Layout

    mine, base = Layout(config, root).perception(SIM, TASK), Layout(BASE_PRESET, root).perception(SIM, TASK)
    if not mine.exists():
        mine.parent.mkdir(parents=True, exist_ok=True)
        mine.symlink_to(base, target_is_directory=True)


def val_tsr(root: Path, config: str, variant: str, seed: int, rung: int) -> float | None:
    path = rung_rows(root, config, variant, seed, rung)
    if not path.exists():
        return None
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return sum(int(r["tsr"]) for r in rows) / len(rows) if len(rows) == len(EXPOSURES) * TRIALS else None


def winner(root: Path, the_plan: dict) -> str | None:
    """The configuration with the higher val TSR at its budget (DP and full averaged, seed 0);
    None until every first training is evaluated at its budget. A tie goes to the cheaper trunk."""
    scores = {}
    for config, c in the_plan["configs"].items():
        rates = [val_tsr(root, config, v, 0, c["steps"][v]) for v in VARIANTS]
        if None in rates:
            return None
        scores[config] = sum(rates) / len(rates)
    return max(scores, key=lambda k: (scores[k], -the_plan["configs"][k]["width"]))


def run(root: Path, jobs_at_once: int = 2) -> None:
    """Every training of the study, `jobs_at_once` side by side (one core each), a rung at a time
    (each a process of `job`), always advancing the trainings that have had the fewest CPU-hours:
    wherever the study stops, every configuration has had about the same compute. Then the
    winner's second seeds, the same way."""
    the_plan = json.loads((root / "convergence_plan.json").read_text())
    _advance(root, the_plan, [(c, v, 0) for c in the_plan["configs"] for v in VARIANTS], jobs_at_once)
    best = winner(root, the_plan)
    if best is None:
        raise SystemExit("convergence: a first training did not finish its evaluations; see the job logs")
    print(f"convergence: {best} has the higher val TSR at its budget; its second seeds", flush=True)
    _advance(root, the_plan, [(best, v, 1) for v in VARIANTS], jobs_at_once)


def next_rung(root: Path, the_plan: dict, training: tuple) -> int | None:
    """The training's first rung not yet evaluated; None when its ladder is done."""
    config, variant, seed = training
    return next((r for r in the_plan["configs"][config]["ladders"][variant]
                 if val_tsr(root, config, variant, seed, r) is None), None)


def cpu_hours(the_plan: dict, config: str, variant: str, steps: int) -> float:
    """A training's CPU-hours at `steps`, at the step time the plan measured (one core)."""
    return steps * the_plan["configs"][config]["step_seconds"][variant] / 3600


def next_jobs(root: Path, the_plan: dict, trainings: list[tuple]) -> list[tuple]:
    """(training, its next rung) for every unfinished training, the one whose next rung costs
    the fewest CPU-hours first."""
    pending = [(t, r) for t in trainings if (r := next_rung(root, the_plan, t)) is not None]
    return sorted(pending, key=lambda tr: (cpu_hours(the_plan, tr[0][0], tr[0][1], tr[1]), tr))


def _advance(root: Path, the_plan: dict, trainings: list[tuple], at_once: int) -> None:
    logs = root / "logs"
    logs.mkdir(exist_ok=True)
    running, failed = {}, []
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    while True:
        busy = {job for job, _, _ in running.values()}
        waiting = next_jobs(root, the_plan, [t for t in trainings if t not in busy and t not in failed])
        while waiting and len(running) < at_once:
            (config, variant, seed), rung = waiting.pop(0)
            log = open(logs / f"{config}-{variant}-seed{seed}.log", "a")
            cmd = [sys.executable, __file__, "job", "--root", str(root), "--config", config, "--variant", variant,
                   "--seed", str(seed), "--until", str(rung)]
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=SOURCE)
            running[proc] = ((config, variant, seed), rung, log)
        if not running:
            break
        time.sleep(10)
        for proc in [p for p in running if p.poll() is not None]:
            job, rung, log = running.pop(proc)
            log.close()
            if proc.returncode:
                failed.append(job)
                print(f"convergence: {job} to step {rung} exited with {proc.returncode}; its log: {log.name}", flush=True)
            else:
                print(f"convergence: {job} evaluated at step {rung} ({time.strftime('%H:%M:%S')})", flush=True)
    if failed:
        raise SystemExit(f"convergence: {len(failed)} training(s) failed: {failed}")


# ---------------------------------------------------------------------------- collect
def collect(root: Path, dest: Path = RESULTS) -> dict:
    """What is committed: the plan, every rung's rows (rung_rows.csv: episodes.csv's columns and
    the rung's step, named so that no reader of episodes files takes it for one), val TSR per
    rung whose evaluation is complete, with Wilson intervals over its episodes, the loss curves (mean per 100 steps), the step seconds each
    training logged and the machines it ran on. A rung's CPU-hours are its steps at the step
    time `plan` measured (the budget's unit); the logged step time, which the host's other
    work inflates, is reported beside it."""
    from scipy.stats import binomtest

    from srg.files import write_json_atomic
    from srg.layout import Layout
    from srg.train import logged_training

    the_plan = json.loads((root / "convergence_plan.json").read_text())
    dest.mkdir(parents=True, exist_ok=True)
    write_json_atomic(dest / "plan.json", the_plan)
    inputs_log = Layout(BASE_PRESET, root).pipeline_logs() / "pipeline.log"
    if inputs_log.exists():  # how long the demos and perception took here (repro/run_budget.py)
        shutil.copyfile(inputs_log, dest / "inputs_pipeline.log")
    episodes, tsr, loss, trainings = [], [], [], {}
    for config, c in the_plan["configs"].items():
        layout = Layout(config, root)
        for variant in VARIANTS:
            for seed in (0, 1):
                run_dir = layout.policy_run(SIM, TASK, variant, seed)
                if not (run_dir / "config.json").exists():
                    continue
                cfg = json.loads((run_dir / "config.json").read_text())
                cost = logged_training(run_dir)
                segments = cfg.get("segments", [])
                trainings[f"{config}/{variant}/seed{seed}"] = {
                    "steps_logged": cost["steps"] if cost else 0, "budget_steps": c["steps"][variant],
                    "logged_step_seconds": round(cost["seconds"] / cost["steps"], 3) if cost and cost["steps"] else None,
                    "planned_step_seconds": c["step_seconds"][variant], "precision": cfg.get("precision"),
                    "segments": segments,
                    "changed_cpu_kind": len({json.dumps(s["cpu"], sort_keys=True) for s in segments}) > 1}
                loss += _loss_curve(run_dir, config, variant, seed)
                for rung in c["ladders"][variant]:
                    path = rung_rows(root, config, variant, seed, rung)
                    if not path.exists():
                        continue
                    with open(path, newline="") as f:
                        got = list(csv.DictReader(f))
                    episodes += [{**r, "step": rung} for r in got]
                    if len(got) < len(EXPOSURES) * TRIALS:
                        continue  # an evaluation under way: its rows are kept, its rate waits for all of them
                    for exposure in (*EXPOSURES, None):
                        cell = [r for r in got if exposure is None or float(r["exposure_ms"]) == exposure]
                        if not cell:
                            continue
                        k, n = sum(int(r["tsr"]) for r in cell), len(cell)
                        ci = binomtest(k, n).proportion_ci(method="wilson")
                        tsr.append({"config": config, "width": c["width"], "variant": variant, "seed": seed,
                                    "step": rung, "cpu_hours": round(cpu_hours(the_plan, config, variant, rung), 3),
                                    "exposure_ms": "all" if exposure is None else f"{exposure:g}", "episodes": n,
                                    "successes": k, "tsr": round(k / n, 4), "ci_low": round(ci.low, 4),
                                    "ci_high": round(ci.high, 4)})
    for name, part in (("rung_rows.csv", episodes), ("val_tsr.csv", tsr), ("loss.csv", loss)):
        if part:
            _write_csv(dest / name, part)
    summary = {"trainings": trainings, "winner": winner(root, the_plan),
               "collected": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "command": "python repro/convergence.py collect --root DIR"}
    if tsr:
        summary["choice"] = choose([{k: str(v) for k, v in r.items()} for r in tsr], the_plan)
    write_json_atomic(dest / "trainings.json", summary)
    if tsr:
        _plot(tsr, dest / "val_tsr.png")
    return summary


def _write_csv(path: Path, rows: list[dict]) -> None:
    from srg.files import atomic_open

    with atomic_open(path, newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _loss_curve(run_dir: Path, config: str, variant: str, seed: int, every: int = 100) -> list[dict]:
    """The training loss, averaged over each `every` steps."""
    log = run_dir / "train_log.csv"
    if not log.exists():
        return []
    with open(log, newline="") as f:
        losses = [float(r["loss"]) for r in csv.DictReader(f)]
    return [{"config": config, "variant": variant, "seed": seed, "step": start + every,
             "mean_loss": round(sum(losses[start:start + every]) / every, 5)}
            for start in range(0, len(losses) - every + 1, every)]


def _plot(rows: list[dict], path: Path) -> None:
    """Val TSR (all three exposures) against steps and against CPU-hours, per configuration,
    variant and seed, with the Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    lines = {}
    for r in rows:
        if r["exposure_ms"] == "all":
            lines.setdefault((r["config"], r["variant"], r["seed"]), []).append(r)
    for (config, variant, seed), pts in sorted(lines.items()):
        pts.sort(key=lambda r: r["step"])
        label = f"{variant} {config.replace('conv-', '')} seed {seed}"
        style = "-" if variant == "full" else "--"
        for ax, x in ((axes[0], "step"), (axes[1], "cpu_hours")):
            xs = [p[x] for p in pts]
            ax.errorbar(xs, [p["tsr"] for p in pts], yerr=[[p["tsr"] - p["ci_low"] for p in pts],
                                                           [p["ci_high"] - p["tsr"] for p in pts]],
                        linestyle=style, marker="o", capsize=3, label=label)
    axes[0].set_xscale("log", base=2)
    axes[0].set_xlabel("training steps (batch 32)")
    axes[1].set_xlabel("CPU-hours of one core (steps x the step time the plan measured)")
    axes[0].set_ylabel("val TSR at 10, 100, 170 ms (20 trials each)")
    axes[0].set_ylim(-0.03, 1.03)
    axes[0].legend(fontsize=7)
    fig.suptitle("Convergence study: PickBig, MuJoCo, validation seeds (95% Wilson intervals)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- choose
# The cpu preset's rule, written before any rung was evaluated: the cheapest (configuration,
# steps) in CPU-hours per training whose last doubling of steps gained less than GAIN of val TSR
# for both variants (seed 0), and whose two training seeds differ there by less than SEED_GAP
# for both; where none does, the winner at its budget, marked as not converged.
GAIN, SEED_GAP = 0.05, 0.10


def choose(tsr_rows: list[dict], the_plan: dict) -> dict:
    """The rule above, on `collect`'s val_tsr.csv rows (all three exposures pooled)."""
    tsr = {(r["config"], r["variant"], int(r["seed"]), int(r["step"])): float(r["tsr"])
           for r in tsr_rows if r["exposure_ms"] == "all"}
    candidates = []
    for config, c in the_plan["configs"].items():
        ladder_ = sorted(set.intersection(*(set(c["ladders"][v]) for v in VARIANTS)))  # rungs both variants have
        for before, rung in zip(ladder_, ladder_[1:]):
            seed0 = [tsr.get((config, v, 0, s)) for v in VARIANTS for s in (before, rung)]
            seed1 = [tsr.get((config, v, 1, rung)) for v in VARIANTS]
            if None in seed0 or None in seed1:
                continue
            gains = {v: tsr[(config, v, 0, rung)] - tsr[(config, v, 0, before)] for v in VARIANTS}
            gaps = {v: abs(tsr[(config, v, 0, rung)] - tsr[(config, v, 1, rung)]) for v in VARIANTS}
            hours = max(cpu_hours(the_plan, config, v, rung) for v in VARIANTS)
            candidates.append({"config": config, "width": c["width"], "steps": rung, "cpu_hours": round(hours, 2),
                               "gain_of_last_doubling": {v: round(g, 4) for v, g in gains.items()},
                               "seed_gap": {v: round(g, 4) for v, g in gaps.items()},
                               "val_tsr": {v: [tsr[(config, v, s, rung)] for s in (0, 1)] for v in VARIANTS},
                               "converged": all(g < GAIN for g in gains.values()),
                               "seeds_agree": all(g < SEED_GAP for g in gaps.values())})
    chosen = min((c for c in candidates if c["converged"] and c["seeds_agree"]), key=lambda c: c["cpu_hours"],
                 default=None)
    if chosen is None:  # the winner at its budget (the higher seed-0 val TSR, DP and full averaged)
        at_budget = [c for c in candidates if c["steps"] == max(the_plan["configs"][c["config"]]["steps"].values())]
        chosen = max(at_budget, key=lambda c: sum(t[0] for t in c["val_tsr"].values()), default=None)
    return {"rule": {"gain_below": GAIN, "seed_gap_below": SEED_GAP}, "candidates": candidates, "chosen": chosen,
            "chosen_by_rule": chosen is not None and chosen["converged"] and chosen["seeds_agree"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=["plan", "run", "job", "collect"])
    ap.add_argument("--root", type=Path, required=True, help="the study's root: demos, runs and rows")
    ap.add_argument("--hours", type=float, default=30.0, help="plan: the study's hours of one 2-core machine")
    ap.add_argument("--config", help="job: the configuration")
    ap.add_argument("--variant", help="job: dp or full")
    ap.add_argument("--seed", type=int, default=0, help="job: the training seed")
    ap.add_argument("--until", type=int, help="job: the last rung to train and evaluate (default: the budget)")
    args = ap.parse_args()
    root = args.root.resolve()
    if args.what == "plan":
        print(json.dumps(plan(root, args.hours), indent=1))
    elif args.what == "job":
        run_job(root, args.config, args.variant, args.seed, args.until)
    elif args.what == "run":
        _prepare(root)
        plan(root, args.hours)
        run(root)
        print(json.dumps(collect(root)["trainings"], indent=1)[:2000])
    else:
        print(json.dumps(collect(root), indent=1)[:4000])


def _prepare(root: Path, allow_dirty: bool = False) -> None:
    """The study's demos and perception models, as the cpu preset makes them (from committed code,
    as every stage a result rests on)."""
    subprocess.run([sys.executable, "-m", "srg", "pipeline", "perception", "--preset", BASE_PRESET, "--tasks", TASK,
                    "--sims", SIM, "--root", str(root), *(["--allow-dirty"] if allow_dirty else [])],
                   check=True, cwd=SOURCE)


if __name__ == "__main__":
    main()
