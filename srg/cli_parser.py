"""The `srg` command line's arguments: one subcommand per command, the common options spelled the
same everywhere (`--task`, `--sim`, `--preset`, `--seed`, `--out`, `--root`). What each command
does is `srg.cli`'s."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from srg.layout import ROOT_ENV

DEVICE_HELP = "where the networks run: auto (CUDA when there is a GPU, else the CPU), cpu, cuda or cuda:N"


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


OTHER_RECORDING_HELP = ("learn from this recording of the demos though the run's first steps or its peers (the other "
                        "models of its task) learnt from another; the report marks every comparison across recordings")


def _train_seed(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if seed < 0:
        raise argparse.ArgumentTypeError(f"a training seed is a whole number >= 0, got {text!r}")
    return seed


def build_parser() -> argparse.ArgumentParser:
    from srg.device import PRECISIONS

    parser = argparse.ArgumentParser(prog="srg", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="tasks, simulators, presets and exposures")
    _add_common(p, task=False, sim=False, preset=False, seed=False)  # --root, taken as every command takes it
    
    p = sub.add_parser("expert", help="run the scripted expert and report TSR/GSR")
    _add_common(p)
    p.add_argument("--episodes", type=int, default=50)
    
    p = sub.add_parser("demos", help="record expert demonstrations")
    _add_common(p, out=True)
    p.add_argument("--episodes", type=int, default=None, help="default: the preset's demos_per_task")
    
    p = sub.add_parser("exposure-strip", help="one scene from both cameras at all ten exposures")
    _add_common(p, out=True)
    
    p = sub.add_parser("perception", help="train and evaluate the depth student and the grasp detector")
    p.add_argument("action", choices=["train-depth", "train-grasp", "eval"])
    _add_common(p, out=True)
    p.add_argument("--kind", choices=["depth", "grasp"], default="depth", help="what `eval` measures")
    p.add_argument("--demos", type=Path, default=None, help="demo folder (default data/<preset>/<sim>/<task>/demos)")
    p.add_argument("--depth", default="student", help="depth provider evaluated / used for the grasp prompt")
    p.add_argument("--detector", default="learned", help="grasp detector evaluated")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--device", default="auto", help=DEVICE_HELP)
    
    p = sub.add_parser("train", help="train one variant's policy on the task's demos")
    _add_common(p, out=True, seed=False)
    p.add_argument("--variant", default="full", help="a file in ablations/ (see `srg list`)")
    p.add_argument("--train-seed", "--seed", dest="train_seed", type=_train_seed, default=0,
                   help="training seed: initialisation, data order, augmentation (default 0); seed N > 0 "
                        "trains into the run folder's seed-N/")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's checkpoint")
    p.add_argument("--fresh", action="store_true", help="start the run folder's training again from step 0")
    p.add_argument("--allow-other-recording", action="store_true", help=OTHER_RECORDING_HELP)
    p.add_argument("--demos", type=Path, default=None, help="demo folder (default data/<preset>/<sim>/<task>/demos)")
    p.add_argument("--threads", type=int, default=max(1, (os.cpu_count() or 1)), help="torch CPU threads")
    p.add_argument("--device", default="auto", help=DEVICE_HELP)
    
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
    
    p = sub.add_parser("viz", help="re-run one evaluation episode from its seed into a rerun recording (.rrd)")
    _add_common(p, task=False, sim=False, seed=False, out=True)
    p.add_argument("--episode", required=True, help="task,sim,variant,exposure_ms,trial (e.g. pickcup,mujoco,full,100,3)")
    p.add_argument("--split", choices=["test", "val"], default="test", help="the trial's seed range")
    p.add_argument("--train-sim", default=None, help="the model trained in this simulator (default: the episode's)")
    p.add_argument("--train-seed", type=_train_seed, default=0, help="which training of the variant (default 0)")
    p.add_argument("--device", default="cpu", help=DEVICE_HELP)
    p.set_defaults(task=None, sim=None, variant=None)

    p = sub.add_parser("report", help="Table 1, its comparison with the paper, plots and claims from episodes.csv")
    _add_common(p, task=False, seed=False)
    p.add_argument("--episodes", type=Path, default=None,
                   help="the rows to report (default: results/<preset>/<sim>/episodes.csv under --root); the report "
                        "goes beside them, the perception curves it plots come from --root")
    p.add_argument("--split", choices=["test", "val"], default="test",
                   help="the rows a table is made of (a table never mixes splits); val writes to val/")
    p.add_argument("--crosssim", action="store_true",
                   help="the cross-simulator report of every simulator's rows: results/<preset>/crosssim.{md,csv}")
    p.set_defaults(task=None)

    p = sub.add_parser("bounds", help="floor and ceiling of a task in a simulator: demonstrations replayed open loop")
    _add_common(p, seed=False)
    p.add_argument("--source-sim", default=None, help="where the demonstrations are recorded (default: --sim)")
    p.add_argument("--trials", type=int, default=None, help="trials of the split (default: the preset's)")
    p.add_argument("--split", choices=["test", "val"], default="test")
    
    p = sub.add_parser("pixels", help="MuJoCo's and PyBullet's first frames of the same scenes, compared")
    _add_common(p, sim=False, seed=False)
    p.add_argument("--trials", type=int, default=None, help="trials of the split (default: the preset's)")
    p.add_argument("--split", choices=["test", "val"], default="test")
    p.set_defaults(sim=None)

    p = sub.add_parser("pipeline", help="the stage graph behind `make table1|demos|perception|strips`")
    p.add_argument("goal", choices=["table1", "demos", "perception", "strips", "crosssim"])
    _add_common(p, task=False, sim=False, seed=False)
    p.add_argument("--sims", default="mujoco", help="simulators, comma- or space-separated (default mujoco)")
    p.add_argument("--tasks", default="", help="tasks (default: every registered task)")
    p.add_argument("--variants", default="", help="variants (default: every file in ablations/)")
    p.add_argument("--cores", type=int, default=None, help="cores the stages share (default: this machine's)")
    p.add_argument("--dry-run", action="store_true", help="print what would run and what is done; run nothing")
    p.add_argument("--allow-other-recording", action="store_true", help="every training: " + OTHER_RECORDING_HELP)
    p.add_argument("--allow-dirty", action="store_true",
                   help="train and sweep from uncommitted code (for development; rows read <commit>+dirty)")
    p.add_argument("--device", default="auto", help=DEVICE_HELP + " (for every stage that runs a network)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="where the sweep stages run their episodes: spawn workers here, or Ray actors")
    p.add_argument("--address", default=None, help="--backend ray: the cluster to join (auto, or host:port)")
    p.add_argument("--workers", type=int, default=None,
                   help="--backend ray: actors per sweep (default: the preset's [eval] workers)")
    p.set_defaults(task=None, sim=None)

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
                   help="every bench but sim: train (or run) in this precision instead of the preset's (auto: "
                        "bfloat16 where this machine runs it natively, else float32); `bench eval`: the policy's "
                        "graphs in it (default: as a sweep runs them)")
    p.add_argument("--profile", action="store_true",
                   help="`bench train`: each variant's step by phase beside the trunk reference, and its top operators")
    p.add_argument("--variants", default="", help="`bench train --profile`: variants (default all)")
    p.add_argument("--threads", type=int, default=None, help="`bench train --profile`: torch threads (default: all cores)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="`bench eval`: ray also sweeps the cells on two Ray actors, beside the local pool")
    p.add_argument("--address", default=None, help="`bench eval --backend ray`: the cluster (default a local Ray)")
    p.add_argument("--device", default="cpu",
                   help=DEVICE_HELP + "; `bench policy|perception|eval|train --profile` (default cpu)")
    p.set_defaults(sim=None)
    return parser
