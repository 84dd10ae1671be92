"""The run context: built once from a command's arguments, checked when built, and rebuilt the
same in a stage's own process from the arguments it hands on."""

import dataclasses

import pytest

from srg.cli import _validate
from srg.cli_parser import build_parser
from srg.context import SPLIT_SEED_BASE, EvalError, RunContext
from srg.layout import ROOT_ENV, Layout
from srg.presets import PRESETS


@pytest.fixture(params=PRESETS.names())
def preset(request):
    return PRESETS.get(request.param)


def test_a_context_of_a_name_is_the_registered_preset_under_its_own_layout(preset, tmp_path):
    ctx = RunContext.of(preset.name, tmp_path)
    assert ctx.preset == preset and ctx.layout == Layout(preset.name, tmp_path)
    assert (ctx.device, ctx.split) == ("auto", "test")


def test_a_changed_preset_keeps_its_changes_and_its_files(preset, tmp_path):
    changed = dataclasses.replace(preset, policy=dataclasses.replace(preset.policy, steps=preset.policy.steps + 1))
    ctx = RunContext.of(preset.name, tmp_path, device="cpu", split="val").with_preset(changed)
    assert ctx.preset.policy.steps == preset.policy.steps + 1
    assert (ctx.layout.root, ctx.device, ctx.split) == (tmp_path.resolve(), "cpu", "val")


def test_files_of_another_preset_are_refused(tmp_path):
    a, b = PRESETS.names()[:2] if len(PRESETS.names()) > 1 else (PRESETS.names()[0], "elsewhere")
    with pytest.raises(ValueError, match="cannot keep its files under"):
        RunContext(PRESETS.get(a), Layout(b, tmp_path))


def test_an_unknown_split_is_an_error_naming_the_splits(tmp_path):
    with pytest.raises(EvalError, match="--split"):
        RunContext.of(PRESETS.names()[0], tmp_path, split="train")
    for split in SPLIT_SEED_BASE:
        assert RunContext.of(PRESETS.names()[0], tmp_path).with_split(split).split == split


def test_a_stage_rebuilds_the_context_it_was_handed(preset, tmp_path, monkeypatch):
    monkeypatch.setenv(ROOT_ENV, str(tmp_path))  # _validate sets it for the process: restored after
    ctx = RunContext.of(preset.name, tmp_path)
    args = build_parser().parse_args(["report", "--sim", "mujoco", *ctx.cli_args()])
    _validate(args)
    assert args.ctx == ctx


def test_the_command_line_builds_the_context_of_its_options(tmp_path, monkeypatch):
    monkeypatch.setenv(ROOT_ENV, str(tmp_path))
    name = PRESETS.names()[0]
    args = build_parser().parse_args(["eval", "--preset", name, "--root", str(tmp_path), "--split", "val",
                                      "--device", "cpu", "--variant", "dp"])
    _validate(args)
    assert args.ctx == RunContext.of(name, tmp_path, device="cpu", split="val")
