"""The `srg` command line (also `python -m srg`). Measuring commands print one JSON object as
their last stdout line; progress bars and logs go to stderr."""

from __future__ import annotations

import errno
import json
import os
import sys
import time
from pathlib import Path

from srg.cli_parser import build_parser


def _emit(obj) -> None:
    """A command's result, its last line on stdout: JSON with undefined numbers (nan) as null."""
    from srg.undefined import finite_or_none

    print(json.dumps(finite_or_none(obj), sort_keys=True, default=str, allow_nan=False), flush=True)


def _validate(args) -> None:
    """Unknown names fail early with the list of valid ones."""
    from srg.context import RunContext
    from srg.layout import set_root
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS

    if getattr(args, "task", None) is not None:
        TASKS.get(args.task)
    for name in ("sim", "train_sim", "source_sim"):
        if getattr(args, name, None) is not None:
            SIMULATORS.get(getattr(args, name))
    if getattr(args, "root", None) is not None:
        set_root(args.root)  # for this process and the ones it starts
    if getattr(args, "preset", None) is not None:  # the one context every step of the command is given
        args.ctx = RunContext.of(args.preset, device=getattr(args, "device", "auto"),
                                 split=getattr(args, "split", None) or "test")
    if getattr(args, "variant", None) is not None:
        from srg.variants import VARIANTS

        VARIANTS.get(args.variant)
    if getattr(args, "address", None) and getattr(args, "backend", "local") != "ray":
        raise ValueError("--address names a Ray cluster; it needs --backend ray")


def cmd_list(args) -> None:
    from srg.exposures import EXPOSURES_MS, NOMINAL_EXPOSURE_MS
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

    env = make_env(args.task, args.sim, image_size=args.ctx.preset.image_size)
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

    episodes = args.episodes if args.episodes is not None else args.ctx.preset.data.demos_per_task
    out = args.out or args.ctx.layout.demos(args.sim, args.task)
    _emit(record_demos(args.task, args.sim, episodes, out, image_size=args.ctx.preset.image_size,
                       first_seed=args.seed))


def cmd_exposure_strip(args) -> None:
    from srg.exposure_strip import exposure_strip

    _emit(exposure_strip(args.task, args.sim, args.out or args.ctx.layout.strip(args.sim, args.task),
                         image_size=args.ctx.preset.image_size, seed=args.seed))


def _demo_dir(args) -> Path:
    return args.demos or args.ctx.layout.demos(args.sim, args.task)


def _training_demo_dirs(args) -> list[Path]:
    """What the perception models `--task` reads train on: its demos, or those of every task the
    preset trains them over."""
    if args.demos:
        return [args.demos]
    return [args.ctx.layout.demos(args.sim, t) for t in args.ctx.preset.perception_tasks(args.task)]


def _perception_dir(args) -> Path:
    return args.out or args.ctx.layout.perception(args.sim, args.ctx.preset.perception_tasks(args.task))


def cmd_perception(args) -> None:
    import torch

    from srg.perception.frames import load_frames

    from srg.device import resolve_precision

    torch.set_num_threads(args.threads)
    p = args.ctx.preset.perception
    precision = resolve_precision(p.precision, args.device)  # "auto": bfloat16 where it is native here
    demos = _training_demo_dirs(args)
    cfg = {"task": args.task, "sim": args.sim, "preset": args.preset,
           "demos": str(demos[0]) if len(demos) == 1 else [str(d) for d in demos]}
    if len(demos) > 1:
        cfg["tasks"] = list(args.ctx.preset.perception_tasks(args.task))
    if args.action == "train-depth":
        from srg.perception.train import train_depth

        frames = load_frames(demos, "train", p.train_fraction)
        _emit(train_depth(frames, _perception_dir(args), steps=p.depth_steps, batch=p.depth_batch, lr=p.lr,
                          width=p.depth_width, augment_prob=p.augment_prob, seed=args.seed, config=cfg,
                          training_images=p.training_images, precision=precision, device=args.device))
    elif args.action == "train-grasp":
        from srg.perception.train import train_grasp

        frames = load_frames(demos, "train", p.train_fraction, cameras=("front",))
        _emit(train_grasp(frames, _perception_dir(args), steps=p.grasp_steps, batch=p.grasp_batch, lr=p.lr,
                          width=p.grasp_width, augment_prob=p.augment_prob, seed=args.seed, config=cfg,
                          training_images=p.training_images, precision=precision, device=args.device))
    else:
        from srg.perception.evaluate import evaluate

        out = args.ctx.layout.perception_results(args.sim, args.task, args.kind)
        _emit(evaluate(args.kind, _demo_dir(args), _perception_dir(args), out, args.ctx.preset, args.sim,
                       seed=args.seed, depth_provider=args.depth, detector=args.detector, device=args.device))


def cmd_train(args) -> None:
    import torch

    from srg.train import train_policy
    from srg.variants import VARIANTS

    torch.set_num_threads(args.threads)
    result = train_policy(args.task, args.sim, VARIANTS.get(args.variant), args.ctx, seed=args.train_seed,
                          out=args.out, resume=args.resume, demo_dir=args.demos, fresh=args.fresh,
                          allow_other_recording=args.allow_other_recording)
    if os.environ.get("RANK", "0") == "0":  # under torchrun, one JSON line from the first process
        _emit(result)


def cmd_eval(args) -> None:
    from srg.eval import missing_cells, stale_rows, sweep
    from srg.exposures import parse_exposures

    if args.check:
        missing = missing_cells(args.task, args.sim, args.variant, args.ctx, parse_exposures(args.exposures),
                                args.trials, args.train_sim, args.out, train_seed=args.train_seed)
        stale = stale_rows(args.task, args.sim, args.variant, args.ctx, args.train_sim, args.out,
                           train_seed=args.train_seed)
        _emit({"variant": args.variant, "task": args.task, "sim": args.sim, "train_seed": args.train_seed,
               "split": args.split, "missing_cells": len(missing), "rows_of_another_model": stale})
        sys.exit(1 if missing or stale else 0)
    _emit(sweep(args.task, args.sim, args.variant, args.ctx, exposures=parse_exposures(args.exposures),
                trials=args.trials, workers=args.workers, train_sim=args.train_sim, out=args.out, fresh=args.fresh,
                repair=args.repair, allow_partial=args.allow_partial,
                train_seed=args.train_seed, backend=args.backend, address=args.address,
                record=args.record))


def cmd_viz(args) -> None:
    from srg.recording import record_episode

    result = record_episode(args.episode, args.ctx, train_sim=args.train_sim, train_seed=args.train_seed,
                            out=args.out)
    print(f"recording: {result['recording']} (open it with `rerun {result['recording']}`)", file=sys.stderr)
    _emit(result)


def cmd_report(args) -> None:
    from srg.report.table1 import report

    if args.crosssim:
        from srg.report.crosssim import crosssim_report

        result = crosssim_report(args.ctx)
        print(f"cross-simulator report: {result['report']}", file=sys.stderr)
        _emit(result)
        return
    result = report(args.ctx, args.sim, episodes=args.episodes)
    print(f"table: {result['table']}", file=sys.stderr)
    _emit(result)


def cmd_bounds(args) -> None:
    from srg.crosssim import bounds

    _emit(bounds(args.task, args.sim, args.source_sim or args.sim, args.ctx, trials=args.trials))


def cmd_pixels(args) -> None:
    from srg.crosssim import pixel_difference

    _emit(pixel_difference(args.task, args.ctx, trials=args.trials))


def cmd_bench(args) -> None:
    from srg.bench import bench_perception, bench_sim
    from srg.files import write_json_atomic
    from srg.sim import SIMULATORS

    sims = [s.strip() for s in args.sims.split(",") if s.strip()]
    for s in sims:
        SIMULATORS.get(s)
    if args.what == "sim":
        result = bench_sim(sims, args.ctx.preset, repeats=args.repeats)
    elif args.what == "perception":
        from srg.bench_train import _with_precision

        ctx = args.ctx.with_preset(_with_precision(args.ctx.preset, args.precision, "perception"))
        result = bench_perception(ctx, sim=sims[0], repeats=max(args.repeats, 5))
    elif args.what == "policy":
        from srg.bench import bench_policy

        from srg.bench_train import _with_precision

        result = bench_policy(args.ctx.with_preset(_with_precision(args.ctx.preset, args.precision)), sim=sims[0])
    elif args.what == "train" and args.profile:
        from srg.bench_train import _with_precision, bench_train_profile
        from srg.variants import VARIANTS

        variants = _names(args.variants, VARIANTS)
        # the step and its trunk reference, in the precision asked for
        ctx = args.ctx.with_preset(_with_precision(args.ctx.preset, args.precision))
        result = bench_train_profile(ctx, sim=sims[0], task=args.task, variants=variants, steps=args.steps,
                                     rounds=args.repeats, threads=args.threads)
    elif args.what == "train":
        from srg.bench_train import bench_train

        result = bench_train(args.ctx, sim=sims[0], task=args.task, variant=args.variant,
                             steps=args.steps, rounds=args.repeats, precision=args.precision)
    else:
        from srg.bench import bench_eval
        from srg.exposures import parse_exposures

        result = bench_eval(args.ctx, sim=sims[0], variant=args.variant, trials=args.episodes,
                            exposures=parse_exposures(args.exposures),
                            backend=args.backend, address=args.address, precision=args.precision or "auto")
    name = "train_profile" if args.what == "train" and args.profile else args.what
    write_json_atomic(args.out or args.ctx.layout.bench(name), result)
    _emit(result)


def _names(text: str | None, registry) -> list[str]:
    """Comma- or space-separated names, each checked against `registry`; all of them if empty."""
    names = [n for n in (text or "").replace(",", " ").split() if n]
    for n in names:
        registry.get(n)
    return names or registry.names()


def cmd_pipeline(args) -> None:
    from srg.pipeline.stages import SweepBackend, run_pipeline
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    result = run_pipeline(args.goal, args.ctx, _names(args.sims, SIMULATORS), _names(args.tasks, TASKS),
                          _names(args.variants, VARIANTS), cores=args.cores, dry_run=args.dry_run,
                          allow_dirty=args.allow_dirty, allow_other_recording=args.allow_other_recording,
                          backend=SweepBackend(args.backend, args.address, args.workers))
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


# `srg <command>` runs COMMANDS[command] (srg.cli_parser builds the arguments of each)
COMMANDS = {"list": cmd_list, "expert": cmd_expert, "demos": cmd_demos, "exposure-strip": cmd_exposure_strip,
            "perception": cmd_perception, "train": cmd_train, "eval": cmd_eval, "viz": cmd_viz, "report": cmd_report,
            "bounds": cmd_bounds, "pixels": cmd_pixels, "pipeline": cmd_pipeline, "bench": cmd_bench}


def main(argv=None) -> int:
    from srg.cluster import ClusterError
    from srg.config import ConfigError
    from srg.data.demos import DemoLoadError
    from srg.pipeline.scheduler import PipelineError
    from srg.registry import UnknownNameError
    from srg.signals import Stopped, stop_on_signals
    from srg.sim.base import SimUnavailableError
    from srg.store import StoreError

    args = build_parser().parse_args(argv)
    try:
        with stop_on_signals():
            _validate(args)
            COMMANDS[args.command](args)
    except Stopped as e:  # what was written is whole (rows, checkpoints); a rerun continues from it
        print(f"srg {args.command}: {e}; what it wrote is kept, run it again to continue", file=sys.stderr)
        return 128 + e.signum
    except (UnknownNameError, SimUnavailableError, ValueError, FileNotFoundError, StoreError, ConfigError,
            PipelineError, DemoLoadError, ClusterError) as e:
        if _raised_by_srg(e):
            print(f"srg {args.command}: error: {e}", file=sys.stderr)
        else:
            print(f"srg {args.command}: error: {_library_error(args, e)}", file=sys.stderr)
        return 2
    except OSError as e:
        if (why := filesystem_error(e)) is None:
            print(f"srg {args.command}: error: {_library_error(args, e)}", file=sys.stderr)
        else:
            print(f"srg {args.command}: error: {why}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - anything else is a bug: one line, and the traceback kept
        print(f"srg {args.command}: error: {_library_error(args, e)}", file=sys.stderr)
        return 2
    return 0


SRG_PACKAGE = Path(__file__).resolve().parent
# what the machine's filesystem refused, and what to do about it (files are written whole:
# rows appended one at a time, checkpoints and reports through a temporary file)
FILESYSTEM_ERRORS = {errno.ENOSPC: "no space left on its device; free some and run it again (what was written is "
                                   "whole)",
                     errno.EDQUOT: "the disk quota is used up; free some and run it again (what was written is whole)",
                     errno.EROFS: "the filesystem is read-only; give a writable --root (or --out)",
                     errno.EISDIR: "is a directory where a file belongs; name a file",
                     errno.ENOTDIR: "a part of the path is a file where a directory belongs",
                     errno.EACCES: "permission denied; give a --root (or --out) this user can write",
                     errno.EPERM: "operation not permitted; give a --root (or --out) this user can write"}


def filesystem_error(e: OSError) -> str | None:
    """One line for an OSError of the filesystem, naming the path; None for any other."""
    what = FILESYSTEM_ERRORS.get(e.errno)
    if what is None:
        return None
    return f"{e.filename}: {what}" if e.filename else what[0].upper() + what[1:]


def _frames(e: BaseException) -> list:
    import traceback

    return traceback.extract_tb(e.__traceback__)


def _in_srg(frame) -> bool:
    return Path(frame.filename).resolve().is_relative_to(SRG_PACKAGE)


def _raised_by_srg(e: BaseException) -> bool:
    """Whether srg's own code raised `e` (its message is written for the user), not a library
    it called (whose message names the library's arguments, not the user's input)."""
    frames = _frames(e)
    return not frames or _in_srg(frames[-1])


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
    ours = [f for f in frames if _in_srg(f)]
    where = f"{_module_of(ours[-1].filename)}.{ours[-1].name}" if ours else "srg"
    raiser = _module_of(frames[-1].filename).split(".")[0] if frames and frames[-1] not in ours else "srg"
    given = {k: v for k, v in vars(args).items()
             if k not in ("command", "ctx") and v not in (None, False, "", [])}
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
