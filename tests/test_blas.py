"""srg/blas.py: numpy's BLAS kernels pinned before numpy loads, the same in a process and its workers."""

import json
import os
import subprocess
import sys

import pytest

from srg import blas

CAN_RUN_HASWELL = blas.HASWELL_FLAGS <= blas.cpu_flags()


def test_cpu_flags_are_read_from_the_flags_line(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: Some CPU\nflags\t\t: fpu sse2 avx2 fma\n\nprocessor\t: 1\n")
    assert blas.cpu_flags(info) == {"fpu", "sse2", "avx2", "fma"}
    info.write_text("processor\t: 0\nFeatures\t: fp asimd\n")  # an Arm CPU: no x86 flags line
    assert blas.cpu_flags(info) == frozenset()
    assert blas.cpu_flags(tmp_path / "absent") == frozenset()


def test_haswell_kernels_are_pinned_only_where_the_cpu_runs_them():
    env = {}
    assert blas.pin_kernels(env, flags=frozenset({"avx2", "fma", "avx512f"}), numpy_loaded=False) == "Haswell"
    assert env == {blas.CORETYPE_ENV: "Haswell"}
    env = {}
    assert blas.pin_kernels(env, flags=frozenset({"avx", "sse4_2"}), numpy_loaded=False) is None
    assert env == {}


@pytest.mark.parametrize("own", ["SkylakeX", ""])
def test_the_users_own_choice_wins(own):
    env = {blas.CORETYPE_ENV: own}
    assert blas.pin_kernels(env, flags=frozenset({"avx2", "fma"}), numpy_loaded=False) == own
    assert env == {blas.CORETYPE_ENV: own}


def test_after_numpy_loaded_the_running_kernels_are_passed_on(monkeypatch):
    monkeypatch.setattr(blas, "loaded_kernels", lambda: [{"internal_api": "openblas", "architecture": "SkylakeX"}])
    env = {}
    assert blas.pin_kernels(env, flags=frozenset({"avx2", "fma"}), numpy_loaded=True) == "SkylakeX"


def _kernels_in_subprocess(first_import: str, env: dict[str, str]) -> dict:
    """A fresh interpreter that imports `first_import` first: the variable it leaves, the kernels
    it runs, and those of a worker it spawns."""
    code = f"""
import {first_import}
import json, multiprocessing, os
import numpy, srg
from srg.blas import kernels_provenance
with multiprocessing.get_context("spawn").Pool(1) as pool:
    worker = pool.apply(kernels_provenance)
print(json.dumps({{"own": kernels_provenance(), "worker": worker}}))
"""
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _architectures(record: dict) -> list[str]:
    return [lib["architecture"] for lib in record["libraries"] if lib["internal_api"] == "openblas"]


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != blas.CORETYPE_ENV}


@pytest.mark.skipif(not CAN_RUN_HASWELL, reason="this CPU cannot run OpenBLAS's Haswell kernels")
def test_srg_first_runs_numpy_on_haswell_kernels_and_so_do_its_workers():
    got = _kernels_in_subprocess("srg", _clean_env())
    assert got["own"][blas.CORETYPE_ENV] == "Haswell"
    assert _architectures(got["own"]) == _architectures(got["worker"]) == ["Haswell"]


def test_numpy_first_keeps_its_kernels_and_its_workers_take_the_same():
    got = _kernels_in_subprocess("numpy", _clean_env())
    running = _architectures(got["own"])
    assert running and _architectures(got["worker"]) == running
    assert got["own"][blas.CORETYPE_ENV] == running[0]


def test_an_empty_choice_leaves_the_kernels_to_the_cpu():
    native = _kernels_in_subprocess("numpy", {**_clean_env(), blas.CORETYPE_ENV: ""})
    assert native["own"][blas.CORETYPE_ENV] == ""
    assert _architectures(native["worker"]) == _architectures(native["own"])


def test_provenance_names_the_kernels():
    from srg.provenance import provenance

    record = provenance()["blas"]
    assert set(record) == {blas.CORETYPE_ENV, "libraries"}
    assert all({"internal_api", "version", "architecture"} <= set(lib) for lib in record["libraries"])


@pytest.mark.parametrize("started_with", [None, "Haswell", ""])
def test_other_code_gets_the_users_choice_not_srgs(monkeypatch, started_with):
    monkeypatch.setattr(blas, "STARTED_WITH", started_with)
    env = blas.environment_for_other_code({"PATH": "/bin", blas.CORETYPE_ENV: "SkylakeX"})
    expected = {"PATH": "/bin"} | ({} if started_with is None else {blas.CORETYPE_ENV: started_with})
    assert env == expected


def test_a_recording_again_runs_with_the_checkouts_own_kernels(monkeypatch, tmp_path):
    from conftest import load_repro_script

    digest = load_repro_script("demo_digest")
    seen = {}
    monkeypatch.setattr(blas, "STARTED_WITH", None)
    monkeypatch.setenv(blas.CORETYPE_ENV, "SkylakeX")  # as srg left it in this process
    monkeypatch.setattr(digest.subprocess, "run", lambda argv, **kw: seen.update(kw))
    digest.record_again(tmp_path, "mujoco", "pickbig", "smoke", 1, tmp_path, env={"EXTRA": "1"})
    assert blas.CORETYPE_ENV not in seen["env"] and seen["env"]["EXTRA"] == "1"
    assert seen["cwd"] == tmp_path
