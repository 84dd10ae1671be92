"""The `srg` command line (also `python -m srg`). Measuring commands print one JSON object as
their last stdout line; progress bars and logs go to stderr."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from srg.layout import ROOT_ENV

DEVICE_HELP = "where the networks run: auto (CUDA when there is a GPU, else the CPU), cpu, cuda or cuda:N"


def _emit(obj) -> None:
    """A command's result, its last line on stdout: JSON with undefined numbers (nan) as null."""
    from srg.undefined import finite_or_none

    print(json.dumps(finite_or_none(obj), sort_keys=True, default=str, allow_nan=False), flush=True)


def _add_common(p, task=True, sim=True, preset=True, seed=True, out=False, out_required=False):
    p.add_argument("--root", type=Path, default=None,
                   help=f"where data/, runs/ and results/ live (default ${ROOT_ENV}, else the checkout)")
    if task:
        p.add_argument("--task", default="pickbig", help="task name (see `srg list`)")
    if sim:
        p.add_argument("--sim", default="mujoco", help="simulator: mujoco or pybullet")
    if preset:
        p.add_argument("--preset", default="cpu", help="preset name (repro/presets/*.toml)")
    if seed:
        p.add_argument("--seed", type=int, default=0, help="first episode seed")
    if out:
        p.add_argument("--out", required=out_required, type=Path, help="output path")


def _validate(args) -> None:
    """Unknown names fail early with the list of valid ones."""
    from srg.layout import Layout, set_root
    from srg.presets import PRESETS
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS

    if getattr(args, "task", None) is not None:
        TASKS.get(args.task)
    for name in ("sim", "train_sim", "source_sim"):
        if getattr(args, name, None) is not None:
            SIMULATORS.get(getattr(args, name))
    if getattr(args, "root", None) is not None:
        set_root(args.root)  # for this process and the ones it starts
    if getattr(args, "preset", None) is not None:
        args.preset_obj = PRESETS.get(args.preset)
        args.layout = Layout(args.preset)
    if getattr(args, "variant", None) is not None:
        from srg.variants import VARIANTS

        VARIANTS.get(args.variant)
    if getattr(args, "address", None) and getattr(args, "backend", "local") != "ray":
        raise ValueError("--address names a Ray cluster; it needs --backend ray")


def cmd_list(args) -> None:
    from srg.camera import EXPOSURES_MS, NOMINAL_EXPOSURE_MS
    from srg.presets import PRESETS
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    listing = {"tasks": TASKS.names(), "simulators": SIMULATORS.names(), "variants": VARIANTS.names(),
               "presets": PRESETS.names(), "exposures_ms": list(EXPOSURES_MS),
               "nominal_exposure_ms": NOMINAL_EXPOSURE_MS}
    for k, v in listing.items():
        print(f"{k:20s} {' '.join(map(str, v)) if isinstance(v, list) else v}", file=sys.stderr)
    _emit(listing)


def cmd_expert(args) -> None:
    import numpy as np
    from tqdm import tqdm

    from srg.env import make_env
    from srg.provenance import provenance

    env = make_env(args.task, args.sim, image_size=args.preset_obj.image_size)
    prov = provenance(task=args.task, sim=args.sim, preset=args.preset, first_seed=args.seed,
                      episodes=args.episodes, physics=env.backend.physics_parameters())
    t0 = time.perf_counter()
    rows = []
    try:
        bar = tqdm(range(args.seed, args.seed + args.episodes), desc=f"expert {args.task}/{args.sim}", unit="ep")
        for seed in bar:
            env.reset(seed=seed)
            expert = env.task.expert(np.random.default_rng(np.random.SeedSequence([seed, 31])))
            expert.reset(env.backend, env.initial_state.target)
            while True:
                _, _, terminated, truncated, info = env.step(expert.act(env.backend))
                if terminated or truncated:
                    break
            rows.append(info)
            bar.set_postfix(tsr=f"{np.mean([r['tsr'] for r in rows]):.2f}")
    finally:
        env.close()
    attempts = sum(r["grasp_attempts"] for r in rows)
    successes = sum(r["grasp_successes"] for r in rows)
    reasons = {}
    for r in rows:
        reasons[r["end_reason"]] = reasons.get(r["end_reason"], 0) + 1
    by_target = {}
    for r in rows:  # per object asked for: a task's cups or items, the few-shot ones among them
        t = by_target.setdefault(r["target"], {"episodes": 0, "tsr": 0, "grasp_attempts": 0, "grasp_successes": 0})
        t["episodes"] += 1
        t["tsr"] += r["tsr"]
        t["grasp_attempts"] += r["grasp_attempts"]
        t["grasp_successes"] += r["grasp_successes"]
    for t in by_target.values():
        t["gsr"] = t["grasp_successes"] / t["grasp_attempts"] if t["grasp_attempts"] else None
        t["tsr"] = t["tsr"] / t["episodes"]
    _emit({"task": args.task, "sim": args.sim, "episodes": len(rows), "tsr": sum(r["tsr"] for r in rows) / len(rows),
           "grasp_attempts": attempts, "grasp_successes": successes, "air_closes": sum(r["air_closes"] for r in rows),
           "gsr": successes / attempts if attempts else None, "end_reasons": reasons, "by_target": by_target,
           "wall_seconds": round(time.perf_counter() - t0, 2), "provenance": prov})


def cmd_demos(args) -> None:
    from srg.data.demos import record_demos

    episodes = args.episodes if args.episodes is not None else args.preset_obj.data.demos_per_task
    out = args.out or args.layout.demos(args.sim, args.task)
    _emit(record_demos(args.task, args.sim, episodes, out, image_size=args.preset_obj.image_size,
                       first_seed=args.seed))


def cmd_exposure_strip(args) -> None:
    from srg.strip import exposure_strip

    _emit(exposure_strip(args.task, args.sim, args.out or args.layout.strip(args.sim, args.task),
                         image_size=args.preset_obj.image_size, seed=args.seed))


def _demo_dir(args) -> Path:
    return args.demos or args.layout.demos(args.sim, args.task)


def _training_demo_dirs(args) -> list[Path]:
    """What the perception models `--task` reads train on: its demos, or those of every task the
    preset trains them over."""
    if args.demos:
        return [args.demos]
    return [args.layout.demos(args.sim, t) for t in args.preset_obj.perception_tasks(args.task)]


def _perception_dir(args) -> Path:
    return args.out or args.layout.perception(args.sim, args.preset_obj.perception_tasks(args.task))


def cmd_perception(args) -> None:
    import torch

    from srg.perception.frames import load_frames

    torch.set_num_threads(args.threads)
    p = args.preset_obj.perception
    demos = _training_demo_dirs(args)
    cfg = {"task": args.task, "sim": args.sim, "preset": args.preset,
           "demos": str(demos[0]) if len(demos) == 1 else [str(d) for d in demos]}
    if len(demos) > 1:
        cfg["tasks"] = list(args.preset_obj.perception_tasks(args.task))
    if args.action == "train-depth":
        from srg.perception.train import train_depth

        frames = load_frames(demos, "train", p.train_fraction)
        _emit(train_depth(frames, _perception_dir(args), steps=p.depth_steps, batch=p.depth_batch, lr=p.lr,
                          width=p.depth_width, augment_prob=p.augment_prob, seed=args.seed, config=cfg,
                          training_images=p.training_images, precision=p.precision, device=args.device))
    elif args.action == "train-grasp":
        from srg.perception.train import train_grasp

        frames = load_frames(demos, "train", p.train_fraction, cameras=("front",))
        _emit(train_grasp(frames, _perception_dir(args), steps=p.grasp_steps, batch=p.grasp_batch, lr=p.lr,
                          width=p.grasp_width, augment_prob=p.augment_prob, seed=args.seed, config=cfg,
                          training_images=p.training_images, precision=p.precision, device=args.device))
    else:
        from srg.perception.evaluate import evaluate

        out = args.layout.perception_results(args.sim, args.task, args.kind)
        _emit(evaluate(args.kind, _demo_dir(args), _perception_dir(args), out, args.preset_obj, args.sim,
                       seed=args.seed, depth_provider=args.depth, detector=args.detector, device=args.device))


def cmd_train(args) -> None:
    import torch

    from srg.train import train_policy
    from srg.variants import VARIANTS

    torch.set_num_threads(args.threads)
    result = train_policy(args.task, args.sim, VARIANTS.get(args.variant), args.preset_obj, seed=args.train_seed,
                          out=args.out, resume=args.resume, demo_dir=args.demos, layout=args.layout, fresh=args.fresh,
                          device=args.device)
    if os.environ.get("RANK", "0") == "0":  # under torchrun, one JSON line from the first process
        _emit(result)


def cmd_eval(args) -> None:
    from srg.eval import missing_cells, parse_exposures, stale_rows, sweep

    if args.check:
        missing = missing_cells(args.task, args.sim, args.variant, args.preset_obj, parse_exposures(args.exposures),
                                args.trials, args.train_sim, args.out, layout=args.layout, split=args.split,
                                train_seed=args.train_seed)
        stale = stale_rows(args.task, args.sim, args.variant, args.preset_obj, args.train_sim, args.out, args.layout,
                           train_seed=args.train_seed, split=args.split)
        _emit({"variant": args.variant, "task": args.task, "sim": args.sim, "train_seed": args.train_seed,
               "split": args.split, "missing_cells": len(missing), "rows_of_another_model": stale})
        sys.exit(1 if missing or stale else 0)
    _emit(sweep(args.task, args.sim, args.variant, args.preset_obj, exposures=parse_exposures(args.exposures),
                trials=args.trials, workers=args.workers, train_sim=args.train_sim, out=args.out, fresh=args.fresh,
                layout=args.layout, repair=args.repair, allow_partial=args.allow_partial, split=args.split,
                train_seed=args.train_seed, device=args.device, backend=args.backend, address=args.address,
                record=args.record))


def cmd_viz(args) -> None:
    from srg.recording import record_episode

    result = record_episode(args.episode, args.preset_obj, args.layout, split=args.split, train_sim=args.train_sim,
                            train_seed=args.train_seed, out=args.out, device=args.device)
    print(f"recording: {result['recording']} (open it with `rerun {result['recording']}`)", file=sys.stderr)
    _emit(result)


def cmd_report(args) -> None:
    from srg.report import report

    if args.crosssim:
        from srg.crosssim import crosssim_report

        result = crosssim_report(args.preset, args.layout, split=args.split)
        print(f"cross-simulator report: {result['report']}", file=sys.stderr)
        _emit(result)
        return
    result = report(args.preset, args.sim, episodes=args.episodes, preset_obj=args.preset_obj, layout=args.layout,
                    split=args.split)
    print(f"table: {result['table']}", file=sys.stderr)
    _emit(result)


def cmd_bounds(args) -> None:
    from srg.crosssim import bounds

    _emit(bounds(args.task, args.sim, args.source_sim or args.sim, args.preset_obj, args.layout, trials=args.trials,
                 split=args.split))


def cmd_pixels(args) -> None:
    from srg.crosssim import pixel_difference

    _emit(pixel_difference(args.task, args.preset_obj, args.layout, trials=args.trials, split=args.split))


def cmd_bench(args) -> None:
    from srg.bench import bench_perception, bench_sim
    from srg.files import write_json_atomic
    from srg.sim import SIMULATORS

    sims = [s.strip() for s in args.sims.split(",") if s.strip()]
    for s in sims:
        SIMULATORS.get(s)
    if args.what == "sim":
        result = bench_sim(sims, args.preset_obj, repeats=args.repeats)
    elif args.what == "perception":
        result = bench_perception(args.preset_obj, sim=sims[0], repeats=max(args.repeats, 5), layout=args.layout,
                                  device=args.device)
    elif args.what == "policy":
        from srg.bench import bench_policy

        result = bench_policy(args.preset_obj, sim=sims[0], layout=args.layout, device=args.device)
    elif args.what == "train" and args.profile:
        from srg.bench import bench_train_profile
        from srg.variants import VARIANTS

        variants = _names(args.variants, VARIANTS)
        result = bench_train_profile(args.preset_obj, sim=sims[0], task=args.task, variants=variants, steps=args.steps,
                                     rounds=args.repeats, threads=args.threads, layout=args.layout,
                                     device=args.device)
    elif args.what == "train":
        from srg.bench import bench_train

        result = bench_train(args.preset_obj, sim=sims[0], task=args.task, variant=args.variant,
                             steps=args.steps, rounds=args.repeats, layout=args.layout, precision=args.precision)
    else:
        from srg.bench import bench_eval
        from srg.eval import parse_exposures

        result = bench_eval(args.preset_obj, sim=sims[0], variant=args.variant, trials=args.episodes,
                            exposures=parse_exposures(args.exposures), layout=args.layout, device=args.device,
                            backend=args.backend, address=args.address)
    name = "train_profile" if args.what == "train" and args.profile else args.what
    write_json_atomic(args.out or args.layout.bench(name), result)
    _emit(result)


def _train_seed(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if seed < 0:
        raise argparse.ArgumentTypeError(f"a training seed is a whole number >= 0, got {text!r}")
    return seed


def _names(text: str | None, registry) -> list[str]:
    """Comma- or space-separated names, each checked against `registry`; all of them if empty."""
    names = [n for n in (text or "").replace(",", " ").split() if n]
    for n in names:
        registry.get(n)
    return names or registry.names()


def cmd_pipeline(args) -> None:
    from srg.pipeline import PipelineStopped, SweepBackend, run_pipeline
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    try:
        result = run_pipeline(args.goal, args.preset_obj, _names(args.sims, SIMULATORS), _names(args.tasks, TASKS),
                              _names(args.variants, VARIANTS), args.layout, cores=args.cores, dry_run=args.dry_run,
                              allow_dirty=args.allow_dirty, device=args.device,
                              backend=SweepBackend(args.backend, args.address, args.workers))
    except PipelineStopped as e:
        print(f"srg pipeline: {e}; its stages were stopped; run it again to continue", file=sys.stderr)
        sys.exit(128 + e.signum)
    if args.dry_run:
        est = result["estimate"]
        unknown = f"; no estimate yet for {', '.join(est['kinds_without_estimate'])}" if est["kinds_without_estimate"] else ""
        print(f"would run {len(result['would_run'])} stage(s), {len(result['done'])} done: about "
              f"{est['seconds'] / 3600:.1f} h on {result['cores']} core(s), from the {est['finished_stages_behind_it']} "
              f"finished stage(s) in the pipeline's event log{unknown}", file=sys.stderr)
    _emit(result)
    if result.get("failed"):
        print(f"srg pipeline: failed: {', '.join(result['failed'])}; see the logs in {result['logs']}", file=sys.stderr)
        sys.exit(1)


def build_parser() -> argparse.ArgumentParser:
    from srg.presets import PRECISIONS

    parser = argparse.ArgumentParser(prog="srg", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="tasks, simulators, presets and exposures")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("expert", help="run the scripted expert and report TSR/GSR")
    _add_common(p)
    p.add_argument("--episodes", type=int, default=50)
    p.set_defaults(func=cmd_expert)

    p = sub.add_parser("demos", help="record expert demonstrations")
    _add_common(p, out=True)
    p.add_argument("--episodes", type=int, default=None, help="default: the preset's demos_per_task")
    p.set_defaults(func=cmd_demos)

    p = sub.add_parser("exposure-strip", help="one scene from both cameras at all ten exposures")
    _add_common(p, out=True)
    p.set_defaults(func=cmd_exposure_strip)

    p = sub.add_parser("perception", help="train and evaluate the depth student and the grasp detector")
    p.add_argument("action", choices=["train-depth", "train-grasp", "eval"])
    _add_common(p, out=True)
    p.add_argument("--kind", choices=["depth", "grasp"], default="depth", help="what `eval` measures")
    p.add_argument("--demos", type=Path, default=None, help="demo folder (default data/<preset>/<sim>/<task>/demos)")
    p.add_argument("--depth", default="student", help="depth provider evaluated / used for the grasp prompt")
    p.add_argument("--detector", default="learned", help="grasp detector evaluated")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--device", default="auto", help=DEVICE_HELP)
    p.set_defaults(func=cmd_perception)

    p = sub.add_parser("train", help="train one variant's policy on the task's demos")
    _add_common(p, out=True, seed=False)
    p.add_argument("--variant", default="full", help="a file in ablations/ (see `srg list`)")
    p.add_argument("--train-seed", "--seed", dest="train_seed", type=_train_seed, default=0,
                   help="training seed: initialisation, data order, augmentation (default 0); seed N > 0 "
                        "trains into the run folder's seed-N/")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's checkpoint")
    p.add_argument("--fresh", action="store_true", help="start the run folder's training again from step 0")
    p.add_argument("--demos", type=Path, default=None, help="demo folder (default data/<preset>/<sim>/<task>/demos)")
    p.add_argument("--threads", type=int, default=max(1, (os.cpu_count() or 1)), help="torch CPU threads")
    p.add_argument("--device", default="auto", help=DEVICE_HELP)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("eval", help="the exposure sweep of one trained model -> results/<preset>/<sim>/episodes.csv")
    _add_common(p, seed=False, out=True)
    p.add_argument("--variant", default="full", help="a file in ablations/ (see `srg list`)")
    p.add_argument("--train-seed", type=_train_seed, default=0, help="which training of the variant (default 0)")
    p.add_argument("--split", choices=["test", "val"], default="test",
                   help="trial seeds: test (default) for the tables alone, val for whatever chooses")
    p.add_argument("--exposures", default=None, help="comma-separated ms (default: the ten of the paper)")
    p.add_argument("--trials", type=int, default=None, help="episodes per exposure (default: the preset's)")
    p.add_argument("--workers", type=int, default=None,
                   help="spawn processes, or Ray actors with --backend ray (default: the preset's)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local: spawn processes here; ray: Ray actors (pip install -e '.[cluster]')")
    p.add_argument("--address", default=None,
                   help="--backend ray: the cluster to join (auto, or host:port); default a local Ray")
    p.add_argument("--train-sim", default=None, help="evaluate the model trained in this simulator (cross-sim)")
    p.add_argument("--device", default="auto", help=DEVICE_HELP + "; auto spreads the workers over the GPUs")
    p.add_argument("--fresh", action="store_true", help="replace this model's rows of the split from another checkpoint")
    p.add_argument("--check", action="store_true",
                   help="run nothing; exit 0 if every cell is written by the model on disk, 1 if not")
    p.add_argument("--repair", action="store_true",
                   help="drop rows of episodes.csv that do not parse (a backup of the file is kept beside it)")
    p.add_argument("--allow-partial", action="store_true",
                   help="sweep a checkpoint short of its preset's steps (its rows' checkpoint reads <hash>+partial<step>)")
    p.add_argument("--record", type=int, default=0, metavar="N",
                   help="keep the first N trials of every exposure as rerun recordings, under recordings/ beside the rows")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("viz", help="re-run one evaluation episode from its seed into a rerun recording (.rrd)")
    _add_common(p, task=False, sim=False, seed=False, out=True)
    p.add_argument("--episode", required=True, help="task,sim,variant,exposure_ms,trial (e.g. pickcup,mujoco,full,100,3)")
    p.add_argument("--split", choices=["test", "val"], default="test", help="the trial's seed range")
    p.add_argument("--train-sim", default=None, help="the model trained in this simulator (default: the episode's)")
    p.add_argument("--train-seed", type=_train_seed, default=0, help="which training of the variant (default 0)")
    p.add_argument("--device", default="cpu", help=DEVICE_HELP)
    p.set_defaults(func=cmd_viz, task=None, sim=None, variant=None)

    p = sub.add_parser("report", help="Table 1, its comparison with the paper, plots and claims from episodes.csv")
    _add_common(p, task=False, seed=False)
    p.add_argument("--episodes", type=Path, default=None, help="default: results/<preset>/<sim>/episodes.csv")
    p.add_argument("--split", choices=["test", "val"], default="test",
                   help="the rows a table is made of (a table never mixes splits); val writes to val/")
    p.add_argument("--crosssim", action="store_true",
                   help="the cross-simulator report of every simulator's rows: results/<preset>/crosssim.{md,csv}")
    p.set_defaults(func=cmd_report, task=None)

    p = sub.add_parser("bounds", help="floor and ceiling of a task in a simulator: demonstrations replayed open loop")
    _add_common(p, seed=False)
    p.add_argument("--source-sim", default=None, help="where the demonstrations are recorded (default: --sim)")
    p.add_argument("--trials", type=int, default=None, help="trials of the split (default: the preset's)")
    p.add_argument("--split", choices=["test", "val"], default="test")
    p.set_defaults(func=cmd_bounds)

    p = sub.add_parser("pixels", help="MuJoCo's and PyBullet's first frames of the same scenes, compared")
    _add_common(p, sim=False, seed=False)
    p.add_argument("--trials", type=int, default=None, help="trials of the split (default: the preset's)")
    p.add_argument("--split", choices=["test", "val"], default="test")
    p.set_defaults(func=cmd_pixels, sim=None)

    p = sub.add_parser("pipeline", help="the stage graph behind `make table1|demos|perception|strips`")
    p.add_argument("goal", choices=["table1", "demos", "perception", "strips", "crosssim"])
    _add_common(p, task=False, sim=False, seed=False)
    p.add_argument("--sims", default="mujoco", help="simulators, comma- or space-separated (default mujoco)")
    p.add_argument("--tasks", default="", help="tasks (default: every registered task)")
    p.add_argument("--variants", default="", help="variants (default: every file in ablations/)")
    p.add_argument("--cores", type=int, default=None, help="cores the stages share (default: this machine's)")
    p.add_argument("--dry-run", action="store_true", help="print what would run and what is done; run nothing")
    p.add_argument("--allow-dirty", action="store_true",
                   help="train and sweep from uncommitted code (for development; rows read <commit>+dirty)")
    p.add_argument("--device", default="auto", help=DEVICE_HELP + " (for every stage that runs a network)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="where the sweep stages run their episodes: spawn workers here, or Ray actors")
    p.add_argument("--address", default=None, help="--backend ray: the cluster to join (auto, or host:port)")
    p.add_argument("--workers", type=int, default=None,
                   help="--backend ray: actors per sweep (default: the preset's [eval] workers)")
    p.set_defaults(func=cmd_pipeline, task=None, sim=None)

    p = sub.add_parser("bench", help="speed figures as JSON under results/bench/")
    p.add_argument("what", choices=["sim", "perception", "policy", "train", "eval"])
    _add_common(p, task=False, sim=False, seed=False, out=True)
    p.add_argument("--sims", default="mujoco,pybullet")
    p.add_argument("--repeats", type=int, default=3, help="timing repeats; medians are reported")
    p.add_argument("--variant", default="full", help="`bench eval`: the trained model to sweep; `bench train`: the variant trained")
    p.add_argument("--episodes", type=int, default=None,
                   help="`bench eval`: trials at each exposure (default: the preset's)")
    p.add_argument("--exposures", default=None,
                   help="`bench eval`: exposures in ms, comma-separated (default: the whole sweep's)")
    p.add_argument("--task", default="pickbig", help="`bench train`: the task whose demos it trains on (see `srg list`)")
    p.add_argument("--steps", type=int, default=12, help="`bench train`: timed training steps per run")
    p.add_argument("--precision", choices=PRECISIONS, default=None,
                   help="`bench train`: train in this precision instead of the preset's")
    p.add_argument("--profile", action="store_true",
                   help="`bench train`: each variant's step by phase beside the trunk reference, and its top operators")
    p.add_argument("--variants", default="", help="`bench train --profile`: variants (default all)")
    p.add_argument("--threads", type=int, default=None, help="`bench train --profile`: torch threads (default: all cores)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="`bench eval`: ray also sweeps the cells on two Ray actors, beside the local pool")
    p.add_argument("--address", default=None, help="`bench eval --backend ray`: the cluster (default a local Ray)")
    p.add_argument("--device", default="cpu",
                   help=DEVICE_HELP + "; `bench policy|perception|eval|train --profile` (default cpu)")
    p.set_defaults(func=cmd_bench, sim=None)
    return parser


def main(argv=None) -> int:
    from srg.cluster import ClusterError
    from srg.config import ConfigError
    from srg.data.demos import DemoLoadError
    from srg.pipeline import PipelineError
    from srg.registry import UnknownNameError
    from srg.sim.base import SimUnavailableError
    from srg.store import StoreError

    args = build_parser().parse_args(argv)
    try:
        _validate(args)
        args.func(args)
    except (UnknownNameError, SimUnavailableError, ValueError, FileNotFoundError, StoreError, ConfigError,
            PipelineError, DemoLoadError, ClusterError) as e:
        if _raised_by_srg(e):
            print(f"srg {args.command}: error: {e}", file=sys.stderr)
        else:
            print(f"srg {args.command}: error: {_library_error(args, e)}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - anything else is a bug: one line, and the traceback kept
        print(f"srg {args.command}: error: {_library_error(args, e)}", file=sys.stderr)
        return 2
    return 0


SRG_PACKAGE = Path(__file__).resolve().parent


def _frames(e: BaseException) -> list:
    import traceback

    return traceback.extract_tb(e.__traceback__)


def _raised_by_srg(e: BaseException) -> bool:
    """Whether srg's own code raised `e` (its message is written for the user), not a library
    it called (whose message names the library's arguments, not the user's input)."""
    frames = _frames(e)
    return not frames or Path(frames[-1].filename).resolve().is_relative_to(SRG_PACKAGE)


def _module_of(filename: str) -> str:
    """The dotted module a source file is, as far as it can tell (`scipy.stats._resampling`)."""
    parts = Path(filename).with_suffix("").parts
    for anchor in ("site-packages", "dist-packages"):
        if anchor in parts:
            return ".".join(parts[parts.index(anchor) + 1:])
    if Path(filename).resolve().is_relative_to(SRG_PACKAGE.parent):
        return ".".join(Path(filename).resolve().relative_to(SRG_PACKAGE.parent).with_suffix("").parts)
    return Path(filename).stem


def _library_error(args, e: BaseException) -> str:
    """One line for an exception srg did not write for the user: the command's input, where in
    srg it happened and what raised it, the traceback kept in a file, and what to do."""
    import tempfile
    import traceback

    frames = _frames(e)
    ours = [f for f in frames if Path(f.filename).resolve().is_relative_to(SRG_PACKAGE)]
    where = f"{_module_of(ours[-1].filename)}.{ours[-1].name}" if ours else "srg"
    raiser = _module_of(frames[-1].filename).split(".")[0] if frames and frames[-1] not in ours else "srg"
    given = {k: v for k, v in vars(args).items()
             if k not in ("func", "command", "preset_obj", "layout") and v not in (None, False, "", [])}
    inputs = " ".join(f"--{k.replace('_', '-')} {v}" if v is not True else f"--{k.replace('_', '-')}"
                      for k, v in sorted(given.items())) or "no options"
    with tempfile.NamedTemporaryFile("w", prefix=f"srg-{args.command}-", suffix=".log", delete=False) as log:
        log.write(f"srg {args.command} {inputs}\n\n" + "".join(traceback.format_exception(e)))
    message = " ".join(str(e).split())[:200] or "no message"
    return (f"{raiser} raised {type(e).__name__} in {where} on `srg {args.command} {inputs}` ({message}); that is "
            f"a bug in srg, not a fault of that input: the traceback is in {log.name}, please report it with that "
            f"file")


if __name__ == "__main__":
    sys.exit(main())
