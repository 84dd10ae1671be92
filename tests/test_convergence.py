"""The convergence study's driver (repro/convergence.py) at toy scale: the smoke preset's demos
and perception, rungs of a few steps, one val trial at one exposure."""

import csv
import json
import shutil

from conftest import load_repro_script


def test_the_study_plans_trains_rung_by_rung_evaluates_each_on_val_seeds_and_collects(tmp_path, monkeypatch):
    conv = load_repro_script("convergence")
    for name, value in (("BASE_PRESET", "smoke"), ("FIRST_RUNG", 2), ("TRIALS", 1), ("EXPOSURES", (100.0,))):
        monkeypatch.setattr(conv, name, value)
    # the step times a plan measures, given: the ladder is what follows from them
    seconds = {1.0: {"dp": 1.0, "full": 1.5}, 0.5: {"dp": 0.2, "full": 0.3}, 0.25: {"dp": 0.1, "full": 0.15}}
    monkeypatch.setattr(conv, "measure_steps", lambda demos, width, precision, steps=10:
                        {"step_seconds": seconds[width], "cpu_steal": 0.0})
    conv._prepare(tmp_path, allow_dirty=True)
    plan = conv.plan(tmp_path, hours=6 * 4 / 3600 / 2, overhead_hours=0.0)  # 4 core-seconds a training
    wide, narrow = conv.config_name(1.0), conv.config_name(0.5)  # 0.5: the widest at 4x the steps
    assert set(plan["configs"]) == {wide, narrow} and plan["split"] == "val"
    assert plan["configs"][wide]["steps"] == {"dp": 4, "full": 2}
    assert plan["configs"][narrow]["ladders"]["full"] == [2, 4, 8, 13]  # doublings, then the budget
    assert conv.plan(tmp_path, hours=99) == plan  # planned once: a rerun keeps the ladder
    for config, variant in ((wide, "dp"), (narrow, "full")):
        conv.run_job(tmp_path, config, variant, 0)
    rows = []
    for config, variant in ((wide, "dp"), (narrow, "full")):
        for rung in plan["configs"][config]["ladders"][variant]:
            path = conv.rung_rows(tmp_path, config, variant, 0, rung)
            with open(path, newline="") as f:
                got = list(csv.DictReader(f))
            assert [(r["split"], r["exposure_ms"], r["variant"], r["preset"]) for r in got] == \
                [("val", "100", variant, config)]
            final = rung == plan["configs"][config]["steps"][variant]
            assert got[0]["checkpoint"].endswith("" if final else f"+partial{rung}")  # each rung its own weights
            rows += got
    run_dir = tmp_path / "runs" / narrow / "mujoco" / "pickbig" / "full"
    assert sorted(p.name for p in run_dir.glob("checkpoint-*.pt")) == [f"checkpoint-{r}.pt" for r in (13, 2, 4, 8)]
    assert json.loads((run_dir / "config.json").read_text())["preset"]["policy"]["backbone_width"] == 0.5
    before = {p: p.stat().st_mtime_ns for p in (tmp_path / "results").rglob("*.csv")}
    conv.run_job(tmp_path, narrow, "full", 0)  # done: nothing trained or evaluated again
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "results").rglob("*.csv")} == before
    # the machine lost (the run gone, the rows kept): trained again to the same weights, so
    # nothing is evaluated again; a rung whose rows are of other weights is set aside and run anew
    shutil.rmtree(run_dir)
    conv.run_job(tmp_path, narrow, "full", 0)
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "results").rglob("*.csv")} == before
    rung4 = conv.rung_rows(tmp_path, narrow, "full", 0, 4)
    rung4.write_text(rung4.read_text().replace(rows[-3]["checkpoint"].split("+")[0], "0" * 16))
    shutil.rmtree(run_dir)
    conv.run_job(tmp_path, narrow, "full", 0)
    assert rung4.with_suffix(f".of-{'0' * 16}.csv").exists()
    with open(rung4, newline="") as f:
        assert [r["checkpoint"] for r in csv.DictReader(f)] == [rows[-3]["checkpoint"]]
    assert conv.winner(tmp_path, plan) is None  # not every first training is done
    first = [(c, v, 0) for c in plan["configs"] for v in ("dp", "full")]
    assert conv.next_jobs(tmp_path, plan, first) == [((narrow, "dp", 0), 2), ((wide, "full", 0), 2)]  # cheapest first
    dest = tmp_path / "collected"
    summary = conv.collect(tmp_path, dest)
    assert set(summary["trainings"]) == {f"{wide}/dp/seed0", f"{narrow}/full/seed0"}
    assert not any(t["changed_cpu_kind"] for t in summary["trainings"].values())
    with open(dest / "val_tsr.csv", newline="") as f:
        tsr = list(csv.DictReader(f))
    assert len([r for r in tsr if r["exposure_ms"] == "all"]) == 6
    assert all(float(r["ci_low"]) <= float(r["tsr"]) <= float(r["ci_high"]) for r in tsr)
    assert "done     perception" in (dest / "inputs_pipeline.log").read_text()  # the inputs' stage times
    assert (dest / "val_tsr.png").stat().st_size > 0 and (dest / "loss.csv").exists() is False  # < 100 steps
    with open(dest / "rung_rows.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == len(rows)


def test_the_preset_rule_takes_the_cheapest_converged_rung_whose_seeds_agree():
    conv = load_repro_script("convergence")
    plan = {"configs": {"wide": {"width": 1.0, "steps": {"dp": 4000, "full": 4000},
                                 "ladders": {"dp": [1000, 2000, 4000], "full": [1000, 2000, 4000]},
                                 "step_seconds": {"dp": 4.0, "full": 6.0}},
                        "narrow": {"width": 0.25, "steps": {"dp": 16000, "full": 16000},
                                   "ladders": {v: [1000, 2000, 4000, 8000, 16000] for v in ("dp", "full")},
                                   "step_seconds": {"dp": 1.0, "full": 1.5}}}}
    curve = {"wide": {1000: 0.3, 2000: 0.5, 4000: 0.6}, "narrow": {1000: 0.2, 2000: 0.4, 4000: 0.6, 8000: 0.63,
                                                                   16000: 0.64}}
    rows = [{"config": c, "variant": v, "seed": "0", "step": str(s), "exposure_ms": "all", "tsr": str(t)}
            for c, pts in curve.items() for v in ("dp", "full") for s, t in pts.items()]
    seed1 = {8000: 0.5, 16000: 0.6}  # at 8000 the seeds differ by 13 points, at 16000 by 4
    rows += [{"config": "narrow", "variant": v, "seed": "1", "step": str(s), "exposure_ms": "all", "tsr": str(t)}
             for v in ("dp", "full") for s, t in seed1.items()]
    got = conv.choose(rows, plan)
    assert got["chosen_by_rule"] and (got["chosen"]["config"], got["chosen"]["steps"]) == ("narrow", 16000)
    assert got["chosen"]["cpu_hours"] == round(16000 * 1.5 / 3600, 2)
    # no second seed agrees: the winner at its budget, and the rule says it did not choose it
    rows = [r for r in rows if not (r["seed"] == "1" and r["step"] == "16000")]
    rows += [{"config": "narrow", "variant": v, "seed": "1", "step": "16000", "exposure_ms": "all", "tsr": "0.3"}
             for v in ("dp", "full")]
    got = conv.choose(rows, plan)
    assert not got["chosen_by_rule"] and (got["chosen"]["config"], got["chosen"]["steps"]) == ("narrow", 16000)
