"""The device choice: names resolve or fail with a clear error; the CPU path is the GPU's code."""

import pytest
import torch

from srg.context import RunContext
from srg.device import DeviceError, forward_precision, resolve_device, rng_state, set_rng_state, to_device


def test_cpu_and_auto_resolve_here_and_a_missing_or_unknown_device_is_an_error():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == (torch.device("cuda", 0) if torch.cuda.is_available() else torch.device("cpu"))
    for bad in ("tpu", "gpu", "cuda:x"):
        with pytest.raises(DeviceError, match="--device takes"):
            resolve_device(bad)
    if not torch.cuda.is_available():
        with pytest.raises(DeviceError, match="no CUDA device"):
            resolve_device("cuda:0")


def test_batches_rng_and_precision_go_through_the_device_helpers_on_the_cpu():
    cpu = torch.device("cpu")
    batch = {"x": torch.ones(2), "prompt": "pick"}
    assert to_device(batch, cpu)["x"] is batch["x"]  # no copy on the CPU
    state = rng_state(cpu)
    a = torch.rand(3)
    set_rng_state(cpu, state)
    assert torch.equal(torch.rand(3), a)
    with forward_precision("bf16", cpu):
        assert (torch.ones(2, 2) @ torch.ones(2, 2)).dtype == torch.bfloat16
    with forward_precision("fp32", cpu):
        assert (torch.ones(2, 2) @ torch.ones(2, 2)).dtype == torch.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device (the GPU check runs it)")
def test_a_checkpoint_trained_on_one_device_loads_and_samples_alike_on_the_other(tmp_path):
    from conftest import SMALL_IMAGE

    from srg.data.demos import record_demos
    from srg.presets import PRESETS
    from srg.train import load_policy, train_policy
    from srg.variants import VARIANTS

    demos = tmp_path / "demos"
    record_demos("pickbig", "mujoco", 2, demos, image_size=SMALL_IMAGE, progress=False)
    for trained_on, loaded_on in (("cuda", "cpu"), ("cpu", "cuda")):
        out = tmp_path / trained_on
        train_policy("pickbig", "mujoco", VARIANTS.get("full"),
                     RunContext.of(PRESETS.get("smoke"), device=trained_on), out=out, demo_dir=demos, progress=False)
        chunks = []
        for device in (trained_on, loaded_on):
            policy = load_policy(out / "checkpoint.pt", device=device).freeze_for_inference("fp32")
            assert {p.device.type for p in policy.parameters()} == {device}
            H, W = SMALL_IMAGE
            obs = {"front_rgb": torch.rand(1, 2, 3, H, W, generator=torch.Generator().manual_seed(0)),
                   "wrist_rgb": torch.rand(1, 2, 3, H, W, generator=torch.Generator().manual_seed(1)),
                   "front_depth": torch.full((1, 2, 1, H, W), 0.8), "grasp_prompt": torch.zeros(1, 2, 8),
                   "state": torch.zeros(1, 2, 8), "prompt_id": torch.ones(1, dtype=torch.long)}
            obs = {k: v.to(device) for k, v in obs.items()}
            chunks.append(policy.predict_action_chunk(obs, torch.Generator().manual_seed(0)).cpu())
        assert torch.allclose(chunks[0], chunks[1], atol=1e-3)


def test_bfloat16_training_on_a_cpu_without_bfloat16_hardware_gets_a_warning(monkeypatch):
    import torch

    from srg.device import native_bf16, precision_warning

    caps = {"cpu_name": "AMD EPYC", "avx2": True, "amx_bf16": False, "avx512_bf16": False}
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: caps)
    assert not native_bf16()
    message = precision_warning("bf16", "cpu")
    assert "AMD EPYC" in message and "no AMX or AVX512-BF16" in message and 'precision is "auto" or "fp32"' in message
    assert "srg bench train --precision" in message  # how to measure it here; no figure of another machine
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: {**caps, "cpu_name": "Intel Xeon", "avx512_f": True})
    assert "Intel Xeon" in precision_warning("bf16", "cpu")
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: caps)
    assert precision_warning("fp32", "cpu") is None  # float32 needs no bfloat16 hardware
    assert precision_warning("bf16", "cuda") is None  # a GPU's autocast is its own
    for hardware in ("amx_bf16", "avx512_bf16"):
        monkeypatch.setattr(torch.cpu, "get_capabilities", lambda h=hardware: {**caps, h: True})
        assert native_bf16() and precision_warning("bf16", "cpu") is None


def test_auto_precision_is_bfloat16_only_where_the_hardware_runs_it(monkeypatch):
    import pytest
    import torch

    from srg.device import inference_precision, resolve_precision

    caps = {"cpu_name": "AMD EPYC", "avx2": True, "amx_bf16": False, "avx512_bf16": False}
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: caps)
    assert resolve_precision("auto", "cpu") == "fp32"
    assert inference_precision("bf16", "cpu") == "fp32"  # a bfloat16-trained policy runs float32 here
    assert resolve_precision("bf16", "cpu") == "bf16" and resolve_precision("fp32", "cpu") == "fp32"  # as asked
    for hardware in ("amx_bf16", "avx512_bf16"):
        monkeypatch.setattr(torch.cpu, "get_capabilities", lambda h=hardware: {**caps, h: True})
        assert resolve_precision("auto", "cpu") == "bf16"
        assert inference_precision("bf16", "cpu") == "bf16" and inference_precision("fp32", "cpu") == "fp32"
    with pytest.raises(ValueError, match="auto, fp32, bf16"):
        resolve_precision("fp16", "cpu")


def test_a_training_records_the_precision_auto_resolved_to_and_keeps_it_on_resume(tmp_path, monkeypatch):
    import dataclasses
    import json

    import torch

    from srg.data.demos import record_demos
    from srg.presets import PRESETS
    from srg.train import load_policy, train_policy
    from srg.variants import VARIANTS

    demos = tmp_path / "demos"
    record_demos("pickbig", "mujoco", 1, demos, image_size=(48, 64), progress=False)
    smoke = PRESETS.get("smoke")
    auto = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, precision="auto", steps=2,
                                                                 checkpoint_every=1))
    no_bf16 = {"cpu_name": "AMD EPYC", "amx_bf16": False, "avx512_bf16": False}
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: no_bf16)
    out = tmp_path / "run"
    train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(auto, device="cpu"), out=out, demo_dir=demos,
                 progress=False, stop_after=1)
    config = json.loads((out / "config.json").read_text())
    assert config["precision"] == "fp32" and config["preset"]["policy"]["precision"] == "auto"
    assert config["segments"][0]["from_step"] == 0 and config["segments"][0]["precision"] == "fp32"
    # resumed on a CPU whose "auto" is bfloat16: it goes on in the precision it started in, and says so
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: {**no_bf16, "amx_bf16": True})
    import pytest

    with pytest.warns(RuntimeWarning) as caught:
        train_policy("pickbig", "mujoco", VARIANTS.get("dp"), RunContext.of(auto, device="cpu"), out=out,
                     demo_dir=demos, progress=False, resume=True)
    said = " ".join(str(w.message) for w in caught)
    assert "goes on in fp32" in said and "another CPU kind" in said
    config = json.loads((out / "config.json").read_text())
    assert config["precision"] == "fp32" and [s["from_step"] for s in config["segments"]] == [0, 1]
    assert config["segments"][1]["cpu"]["native_bf16"] and not config["segments"][0]["cpu"]["native_bf16"]
    assert load_policy(out / "checkpoint.pt").trained_precision == "fp32"


def test_a_pipeline_that_would_train_in_bfloat16_without_the_hardware_says_so(tmp_path, monkeypatch):
    import dataclasses

    import torch

    from srg.pipeline.stages import run_pipeline
    from srg.presets import PRESETS
    from srg.sim import SIMULATORS
    from srg.tasks import TASKS
    from srg.variants import VARIANTS

    smoke = PRESETS.get("smoke")
    bf16 = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, precision="bf16"))
    args = ([SIMULATORS.names()[0]], [TASKS.names()[0]], [VARIANTS.names()[0]])
    monkeypatch.setattr(torch.cpu, "get_capabilities", lambda: {"cpu_name": "AMD EPYC"})
    (warning,) = run_pipeline("table1", RunContext.of(bf16, tmp_path, device="cpu"), *args, dry_run=True)["warnings"]
    assert "no AMX or AVX512-BF16" in warning
    fp32 = dataclasses.replace(smoke, policy=dataclasses.replace(smoke.policy, precision="fp32"))
    assert run_pipeline("table1", RunContext.of(fp32, tmp_path, device="cpu"), *args, dry_run=True)["warnings"] == []
    nothing_trains = run_pipeline("demos", RunContext.of(bf16, tmp_path, device="cpu"), *args, dry_run=True)
    assert nothing_trains["warnings"] == []
