"""Devices and precision of the torch detectors (the training engine, ``models._engine``)."""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from vorausad.cli.main import cli
from vorausad.errors import ConfigError
from vorausad.models._torch import amp_dtype, resolve_device
from vorausad.models.base import Detector
from vorausad.models.registry import available_detectors, get_detector_class

TORCH_DETECTORS = [n for n in available_detectors() if "device" in get_detector_class(n).param_names()]
TINY: dict[str, dict[str, Any]] = {
    "mvt-flow": {"n_blocks": 2, "scale": 1, "kernels": (3, 1, 1), "n_hidden_layers": 0, "epochs": 2, "batch_size": 4},
    "cae": {"hidden_channels": 8, "latent_channels": 4, "epochs": 2, "batch_size": 4},
    "lstm-vae": {"hidden_size": 8, "latent_size": 4, "epochs": 2, "batch_size": 4},
    "ganf": {"hidden_size": 4, "patch_len": 4, "max_outer": 1, "final_epochs": 1, "batch_size": 4},
}
NO_CUDA = not torch.cuda.is_available()


def test_every_torch_detector_has_device_and_precision() -> None:
    assert set(TORCH_DETECTORS) == {"mvt-flow", "cae", "lstm-vae", "ganf"}
    for name in TORCH_DETECTORS:
        assert {"device", "precision"} <= set(get_detector_class(name).param_names())


def test_resolve_device() -> None:
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type in ("cpu", "cuda", "mps")
    with pytest.raises(ConfigError, match="unknown device 'tpu'"):
        resolve_device("tpu")
    if NO_CUDA:
        with pytest.raises(ConfigError, match="device 'cuda:1' is not available"):
            resolve_device("cuda:1")


def test_precision_choice() -> None:
    cpu = torch.device("cpu")
    assert amp_dtype("fp32", cpu) is None
    assert amp_dtype("bf16", cpu) in (None, torch.bfloat16)  # bf16 only where the CPU has bf16 units
    assert amp_dtype("auto", cpu) == amp_dtype("bf16", cpu)


@pytest.mark.parametrize("name", TORCH_DETECTORS)
def test_model_files_are_device_independent(name: str, make_dataset: Any, tmp_path: Path) -> None:
    """A model trained with device "cpu" and loaded with "auto" (or set to "cpu") gives the same scores."""
    torch.set_num_threads(1)
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=32, n_signals=4)
    det = get_detector_class(name)(**TINY[name], device="cpu", precision="fp32").fit(ds.train)
    assert det.device_used_ == "cpu" and det.precision_used_ == "fp32"
    det.save(tmp_path / "m")
    back = Detector.load(tmp_path / "m")
    back.device = "auto"
    np.testing.assert_allclose(back.score(ds.test), det.score(ds.test), rtol=1e-5, atol=1e-6)
    assert back.history_ == det.history_


def test_checkpoint_continues_on_another_device(make_dataset: Any, tmp_path: Path) -> None:
    """``device`` is not part of a checkpoint's key: a run stopped on one device continues on another."""
    from vorausad.models.mvt_flow.detector import MVTFlowDetector

    ds = make_dataset(n_train=8, n_test_normal=2, n_anomalous=2, n_steps=32, n_signals=4)
    params = {**TINY["mvt-flow"], "epochs": 3, "precision": "fp32"}
    whole = MVTFlowDetector(**params, device="cpu").fit(ds.train)

    class Stop(Exception):
        pass

    def stop(done: int, total: int, info: dict[str, float]) -> None:
        if done == 1:
            raise Stop

    ckpt = tmp_path / "state.pt"
    with pytest.raises(Stop):
        MVTFlowDetector(**params, device="cpu").fit(ds.train, checkpoint=ckpt, progress=stop)
    resumed = MVTFlowDetector(**params, device="auto").fit(ds.train, checkpoint=ckpt)
    if resolve_device("auto").type == "cpu":
        np.testing.assert_array_equal(resumed.score(ds.test), whole.score(ds.test))


@pytest.mark.skipif(not NO_CUDA, reason="this machine has a CUDA GPU")
@pytest.mark.parametrize("command", ["train", "score", "benchmark"])
def test_unavailable_device_is_one_error_line(command: str, official_parquet: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    if command == "train":
        args = ["train", "--data", str(official_parquet), "--method", "cae", "--preset", "quick", "--out", str(tmp_path / "m"), "--device", "cuda"]
    elif command == "score":
        ok = runner.invoke(cli, ["train", "--data", str(official_parquet), "--method", "pca", "--preset", "quick", "--out", str(tmp_path / "m")])
        assert ok.exit_code == 0, ok.output
        args = ["score", "--model", str(tmp_path / "m"), "--data", str(official_parquet), "--out", str(tmp_path / "s.csv"), "--device", "cuda:0"]
    else:
        args = ["benchmark", "--data", str(official_parquet), "--methods", "pca", "--out", str(tmp_path / "b"), "--device", "cuda"]
    result = runner.invoke(cli, args)
    assert result.exit_code == 2
    lines = [line for line in result.output.strip().splitlines() if line.strip()]
    assert lines[-1].startswith("error: device 'cuda") and "not available" in lines[-1]
    assert "Traceback" not in result.output
    assert not (tmp_path / "m").exists() or command == "score"


def test_cpu_only_method_refuses_a_gpu_for_train(official_parquet: Path, tmp_path: Path) -> None:
    from vorausad.benchmark.single import device_params

    cls = get_detector_class("pca")
    assert device_params(cls, "cpu") == {}
    assert device_params(cls, "auto", strict=False) == {}
    if NO_CUDA:
        with pytest.raises(ConfigError, match="not available"):
            device_params(cls, "cuda")
    with pytest.raises(ConfigError, match="--device: the value must be auto, cpu, cuda, cuda:N or mps, got 'gpu0'"):
        device_params(cls, "gpu0")
    assert device_params(get_detector_class("cae"), "cpu") == {"device": "cpu"}


@pytest.mark.parametrize("name", TORCH_DETECTORS)
def test_compile_mode_traces_loss_and_scores_and_changes_nothing(name: str, make_dataset: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """``compile_mode`` sends the loss and the per-step scores through ``torch.compile``; traced by
    dynamo (the "eager" backend: no code generation), training and scores equal the plain run's."""
    from vorausad.models import _engine

    torch.set_num_threads(1)
    monkeypatch.setattr(_engine, "COMPILE_BACKEND", "eager")
    calls: list[str] = []
    real = torch.compile

    def counting(fn: Any, **kwargs: Any) -> Any:
        calls.append(fn.__name__)
        assert kwargs["backend"] == "eager" and kwargs["dynamic"] is True
        return real(fn, **kwargs)

    monkeypatch.setattr(torch, "compile", counting)
    torch._dynamo.reset()
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=32, n_signals=4)
    cls = get_detector_class(name)
    plain = cls(**TINY[name], device="cpu", precision="fp32").fit(ds.train)
    assert calls == []
    compiled = cls(**TINY[name], device="cpu", precision="fp32", compile_mode="default").fit(ds.train)
    assert calls == ["_loss"]
    np.testing.assert_allclose(compiled.history_["loss"], plain.history_["loss"], rtol=1e-5)
    np.testing.assert_allclose(compiled.score(ds.test), plain.score(ds.test), rtol=1e-5, atol=1e-6)
    assert calls == ["_loss", "_step_scores"]
    with pytest.raises(ConfigError, match="compile_mode must be one of off, default"):
        cls(**TINY[name], compile_mode="fast")


def test_compile_mode_is_a_runtime_parameter(make_dataset: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Not part of a checkpoint's key or of a saved model's training identity: a model saved
    compiled loads and scores uncompiled; ``vorausad benchmark --compile`` sets it on the torch
    detectors only."""
    from vorausad.benchmark.single import compile_params
    from vorausad.models import _engine
    from vorausad.models.base import RUNTIME_PARAMS

    assert "compile_mode" in RUNTIME_PARAMS
    torch.set_num_threads(1)
    monkeypatch.setattr(_engine, "COMPILE_BACKEND", "eager")
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=32, n_signals=4)
    det = get_detector_class("cae")(**TINY["cae"], device="cpu", precision="fp32", compile_mode="default").fit(ds.train)
    det.save(tmp_path / "m")
    back = Detector.load(tmp_path / "m")
    back.compile_mode = "off"
    np.testing.assert_allclose(back.score(ds.test), det.score(ds.test), rtol=1e-5, atol=1e-6)
    assert compile_params(get_detector_class("cae"), "max-autotune") == {"compile_mode": "max-autotune"}
    assert compile_params(get_detector_class("pca"), "default") == {} and compile_params(get_detector_class("cae"), None) == {}
    res = CliRunner().invoke(cli, ["benchmark", "--compile", "turbo"])
    assert res.exit_code == 2 and "turbo" in res.output
    res = CliRunner().invoke(cli, ["score", "--model", str(tmp_path / "m"), "--data", "x.parquet", "--out", "s.csv", "--compile", "turbo"])
    assert res.exit_code == 2 and "turbo" in res.output


def test_score_compile_sets_the_loaded_models_runtime_parameter(make_dataset: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """``vorausad score --compile MODE`` sets ``compile_mode`` on a loaded torch model (it is not
    saved with it), and leaves detectors without one alone; the compiled scores are the plain ones."""
    from vorausad.benchmark.single import set_compile
    from vorausad.models import _engine

    torch.set_num_threads(1)
    monkeypatch.setattr(_engine, "COMPILE_BACKEND", "eager")
    torch._dynamo.reset()
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=32, n_signals=4)
    det = get_detector_class("cae")(**TINY["cae"], device="cpu", precision="fp32").fit(ds.train)
    plain = det.score(ds.test)
    assert set_compile(det, None).compile_mode == "off"
    assert set_compile(det, "default").compile_mode == "default"
    np.testing.assert_allclose(det.score(ds.test), plain, rtol=1e-5, atol=1e-6)
    pca = get_detector_class("pca")(n_components=2).fit(ds.train)
    assert set_compile(pca, "default") is pca and not hasattr(pca, "compile_mode")


def _retain_in_child(env_value: str | None) -> tuple[bool, int]:
    """(retain_freed_memory()'s answer, page faults of 20 rounds of allocating three 40 MB torch
    arrays and freeing them, after 3 rounds of warm-up) in a fresh process, with
    VORAUSAD_RETAIN_MEMORY set to ``env_value``."""
    import json
    import os
    import subprocess
    import sys

    code = (
        "import json, resource, torch\n"
        "from vorausad.models import _torch\n"
        "on = _torch.retain_freed_memory()\n"
        "def step():\n"
        "    return [float(torch.full((5 << 20,), 1.0, dtype=torch.float64)[-1]) for _ in range(3)]\n"
        "for _ in range(3):\n"
        "    step()\n"
        "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "for _ in range(20):\n"
        "    step()\n"
        "print(json.dumps([on, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0]))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "VORAUSAD_RETAIN_MEMORY"}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1] / "src")
    if env_value is not None:
        env["VORAUSAD_RETAIN_MEMORY"] = env_value
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True, timeout=120)
    on, faults = json.loads(out.stdout)
    return bool(on), int(faults)


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc's mallopt")
def test_retained_memory_saves_the_page_faults_of_large_arrays() -> None:
    """With glibc's defaults every 40 MB array is mapped fresh and faulted in page by page (10,240
    faults of 4 KiB each time, fewer where the kernel gives huge pages unasked); with the switches
    set the freed blocks are reused without faults. ``=0`` opts out."""
    on, faults = _retain_in_child(None)
    off, faults_off = _retain_in_child("0")
    assert on and not off
    assert faults < 100
    assert faults_off > 60 * 10  # at least 10 faults per array, even in 2 MB huge pages


@pytest.mark.parametrize("name", TORCH_DETECTORS)
def test_fit_and_score_keep_freed_memory(name: str, make_dataset: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every torch detector's training and scoring set malloc's switches first (models._engine)."""
    from vorausad.models import _torch

    calls: list[str] = []
    monkeypatch.setattr(_torch, "retain_freed_memory", lambda: calls.append("retain") or True)
    ds = make_dataset(n_train=8, n_test_normal=2, n_anomalous=2, n_steps=16, n_signals=4)
    det = get_detector_class(name)(**TINY[name], precision="fp32").fit(ds.train)
    assert calls == ["retain"]
    det.score(ds.test)
    assert calls == ["retain", "retain"]
