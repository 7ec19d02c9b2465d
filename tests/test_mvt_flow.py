"""MVT-Flow network and detector: invertibility, log-det, masking, parameters, training, persistence."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from vorausad.models.mvt_flow.network import MVTFlow, count_parameters, expected_parameters, soft_clamp


def _random_flow(n_signals: int, **kw: object) -> MVTFlow:
    torch.manual_seed(0)
    flow = MVTFlow(n_signals, **kw).double()  # type: ignore[arg-type]
    with torch.no_grad():
        for p in flow.parameters():  # the last convs start at zero (identity); randomise all
            p.copy_(torch.randn_like(p) * 0.3)
    return flow


def test_soft_clamp_bounded_and_odd() -> None:
    s = torch.linspace(-100, 100, 101, dtype=torch.float64)
    out = soft_clamp(s, 1.2)
    assert out.abs().max() < 1.2
    assert torch.allclose(soft_clamp(-s, 1.2), -out)
    small = torch.tensor([1e-4], dtype=torch.float64)  # slope 2/pi at zero (paper's formula)
    assert torch.allclose(soft_clamp(small, 1.2), small * 2 / np.pi, rtol=1e-6)


@pytest.mark.parametrize("n_signals", [4, 5])
def test_inverse_of_forward(n_signals: int) -> None:
    flow = _random_flow(n_signals, n_blocks=3, kernels=(5, 1, 1), dilations=(2, 1, 1))
    x = torch.randn(3, 30, n_signals, dtype=torch.float64)
    z, log_jac = flow(x)
    assert z.shape == x.shape and log_jac.shape == x.shape
    assert not torch.allclose(z, x)
    assert torch.allclose(flow.inverse(z), x, atol=1e-10)


def test_inverse_with_mask_on_real_steps() -> None:
    flow = _random_flow(4, n_blocks=2, kernels=(5, 1, 1))
    x = torch.randn(2, 20, 4, dtype=torch.float64)
    mask = torch.ones(2, 20, dtype=torch.bool)
    mask[0, 14:] = False
    z, _ = flow(x, mask)
    back = flow.inverse(z, mask)
    assert torch.allclose(back[mask], x[mask], atol=1e-10)


@pytest.mark.parametrize("n_hidden_layers", [0, 1])
def test_log_det_matches_brute_force_jacobian(n_hidden_layers: int) -> None:
    flow = _random_flow(3, n_blocks=2, kernels=(3, 1, 1), dilations=(2, 1, 1), n_hidden_layers=n_hidden_layers)
    x = torch.randn(1, 6, 3, dtype=torch.float64)
    jac = torch.autograd.functional.jacobian(lambda v: flow(v.view(1, 6, 3))[0].reshape(-1), x.reshape(-1))
    sign, logabs = torch.linalg.slogdet(jac)
    _, log_jac = flow(x)
    assert torch.allclose(log_jac.sum(), logabs, atol=1e-8)
    # per-step NLL uses the same log-det
    z, _ = flow(x)
    nll = flow.nll_steps(x)
    assert torch.allclose(nll.sum(), 0.5 * z.square().sum() - logabs, atol=1e-8)


def test_log_det_on_real_steps_of_a_padded_cycle() -> None:
    flow = _random_flow(4, n_blocks=2, kernels=(3, 1, 1))
    length, t = 5, 8
    x = torch.randn(1, t, 4, dtype=torch.float64)
    mask = torch.zeros(1, t, dtype=torch.bool)
    mask[0, :length] = True

    def real_map(v: torch.Tensor) -> torch.Tensor:
        full = x.clone()
        full[0, :length] = v.view(length, 4)
        return flow(full, mask)[0][0, :length].reshape(-1)

    jac = torch.autograd.functional.jacobian(real_map, x[0, :length].reshape(-1))
    _, logabs = torch.linalg.slogdet(jac)
    _, log_jac = flow(x, mask)
    assert torch.allclose(log_jac[0, :length].sum(), logabs, atol=1e-8)


def test_padding_changes_no_output_on_real_steps() -> None:
    flow = _random_flow(5, n_blocks=3, kernels=(5, 1, 1), dilations=(2, 1, 1))
    length = 17
    alone = torch.randn(1, length, 5, dtype=torch.float64)
    ref = flow.nll_steps(alone)
    for pad, fill in ((3, 0.0), (40, 0.0), (25, 7.0)):
        x = torch.cat([alone, torch.full((1, pad, 5), fill, dtype=torch.float64)], dim=1)
        mask = torch.zeros(1, length + pad, dtype=torch.bool)
        mask[0, :length] = True
        nll = flow.nll_steps(x, mask)
        assert torch.allclose(nll[0, :length], ref[0], atol=1e-10)
        assert torch.all(nll[0, length:] == 0)
        z, lj = flow(x, mask)
        z0, lj0 = flow(alone)
        assert torch.allclose(z[0, :length], z0[0], atol=1e-10)
        assert torch.allclose(lj[0, :length], lj0[0], atol=1e-10)


def test_forward_and_nll_steps_agree() -> None:
    flow = _random_flow(6, n_blocks=2, kernels=(5, 1, 1))
    x = torch.randn(2, 12, 6, dtype=torch.float64)
    mask = torch.ones(2, 12, dtype=torch.bool)
    mask[1, 9:] = False
    z, lj = flow(x, mask)
    expected = (0.5 * z.square().sum(-1) - lj.sum(-1)) * mask
    assert torch.allclose(flow.nll_steps(x, mask), expected, atol=1e-10)


@pytest.mark.parametrize(("n_signals", "n_hidden"), [(130, 0), (130, 1), (7, 2)])
def test_parameter_count_formula(n_signals: int, n_hidden: int) -> None:
    flow = MVTFlow(n_signals, n_hidden_layers=n_hidden)
    assert count_parameters(flow) == expected_parameters(n_signals, n_hidden_layers=n_hidden)


def test_reference_configuration_has_2_03_million_parameters() -> None:
    # 4 blocks, r=2, kernels 13/1 with no hidden layer: 2,031,120 parameters for 130 signals.
    assert expected_parameters(130, n_hidden_layers=0) == 2_031_120
    assert count_parameters(MVTFlow(130, n_hidden_layers=0)) == 2_031_120


def test_permutations_fixed_by_seed_and_saved_as_buffers() -> None:
    a, b, c = MVTFlow(8, perm_seed=1), MVTFlow(8, perm_seed=1), MVTFlow(8, perm_seed=2)
    pa = [blk.perm.tolist() for blk in a.blocks]
    assert pa == [blk.perm.tolist() for blk in b.blocks]
    assert pa != [blk.perm.tolist() for blk in c.blocks]
    assert "blocks.0.perm" in a.state_dict()
    assert sorted(pa[0]) == list(range(8))


def test_starts_at_identity() -> None:
    flow = MVTFlow(4)
    x = torch.randn(2, 10, 4)
    z, lj = flow(x)
    # identity up to the composed permutation of the signals
    assert torch.allclose(z.sort(dim=-1).values, x.sort(dim=-1).values, atol=1e-6)
    assert torch.all(lj == 0)


def test_rejects_single_signal() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        MVTFlow(1)


# -- detector ---------------------------------------------------------------------------------
from vorausad.errors import ConfigError, DataError, ModelFileError, TrainingError  # noqa: E402
from vorausad.models.base import Detector  # noqa: E402
from vorausad.models.mvt_flow.detector import MVTFlowDetector  # noqa: E402

TINY = {"n_blocks": 2, "scale": 1, "kernels": (5, 1, 1), "n_hidden_layers": 0, "epochs": 3, "batch_size": 4, "lr": 3e-3, "seed": 3}


@pytest.fixture(scope="module")
def tiny_data():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import episodes_factory

    train = episodes_factory(12, 0, 40, 5, seed=1, ragged=True)
    test = episodes_factory(6, 6, 40, 5, seed=2, ragged=True)
    return train, test


@pytest.fixture(scope="module")
def fitted(tiny_data):
    torch.set_num_threads(1)
    return MVTFlowDetector(**TINY).fit(tiny_data[0])


def test_detector_scores_and_timesteps_consistent(fitted, tiny_data) -> None:
    _, test = tiny_data
    scores = fitted.score(test)
    steps = fitted.score_timesteps(test)
    assert scores.shape == (len(test),) and steps.shape == test.mask.shape
    assert np.all(np.isfinite(scores))
    # default: the largest mean over score_window_s seconds of real steps (brute force here)
    w = max(1, int(round(fitted.score_window_s * test.hz)))
    for i in range(len(test)):
        n = int(test.mask[i].sum())
        best = max(steps[i, a : a + w].mean() for a in range(n - w + 1)) if n >= w else steps[i, :n].mean()
        assert np.isclose(scores[i], best)
    fitted.score_reduce = "mean"
    assert np.allclose(fitted.score(test), steps.sum(axis=1) / test.mask.sum(axis=1))
    fitted.score_reduce = "window_max"
    assert np.all(steps[~test.mask] == 0)
    from sklearn.metrics import roc_auc_score

    assert roc_auc_score(test.anomaly, scores) > 0.8
    assert len(fitted.history_["loss"]) == 3
    assert fitted.history_["loss"][-1] < fitted.history_["loss"][0]


def test_detector_scores_unchanged_by_extra_padding(fitted, tiny_data) -> None:
    _, test = tiny_data
    ref = fitted.score(test)
    n, t, s = test.x.shape
    x = np.concatenate([test.x, np.zeros((n, 30, s), np.float32)], axis=1)
    mask = np.concatenate([test.mask, np.zeros((n, 30), bool)], axis=1)
    longer = replace(test, x=x, mask=mask)
    assert np.allclose(fitted.score(longer), ref, rtol=1e-5)
    # and each cycle scored alone, cut to its own length, gives the same number
    for i in (0, 7):
        length = int(test.lengths[i])
        alone = replace(test[i], x=test.x[i : i + 1, :length].copy(), mask=test.mask[i : i + 1, :length].copy())
        assert np.allclose(fitted.score(alone), ref[i], rtol=1e-5)


def test_training_loss_is_the_mean_element_nll(fitted, tiny_data) -> None:
    train, _ = tiny_data
    per_cycle = fitted.score(train)
    loss = per_cycle.sum() / (train.mask.sum() * train.n_signals)
    assert np.isfinite(loss) and loss < fitted.history_["loss"][0]


def test_detector_deterministic_for_a_seed(fitted, tiny_data) -> None:
    train, test = tiny_data
    again = MVTFlowDetector(**TINY).fit(train)
    assert np.array_equal(again.score(test), fitted.score(test))
    other = MVTFlowDetector(**{**TINY, "seed": 4}).fit(train)
    assert not np.allclose(other.score(test), fitted.score(test))


def test_detector_save_load_round_trip(fitted, tiny_data, tmp_path) -> None:
    _, test = tiny_data
    fitted.save(tmp_path / "m")
    back = Detector.load(tmp_path / "m")
    assert isinstance(back, MVTFlowDetector)
    assert back.get_params() == fitted.get_params()
    assert np.array_equal(back.score(test), fitted.score(test))
    assert back.history_ == fitted.history_


def test_detector_rejects_other_signals(fitted, tiny_data) -> None:
    _, test = tiny_data
    renamed = replace(test, signal_names=("a",) + test.signal_names[1:])
    with pytest.raises(ModelFileError, match="signals differ"):
        fitted.score(renamed)


def test_detector_rejects_mask_with_holes(fitted, tiny_data) -> None:
    _, test = tiny_data
    mask = test.mask.copy()
    mask[0, 3] = False
    with pytest.raises(DataError, match="padding between real time steps"):
        fitted.score(replace(test, mask=mask))


def test_nan_loss_names_the_epoch(tiny_data) -> None:
    train, _ = tiny_data
    x = train.x.copy()
    x[2, 5, 1] = np.nan
    with pytest.raises(TrainingError, match="epoch 1/"):
        MVTFlowDetector(**TINY).fit(replace(train, x=x))


def test_validation_split_and_early_stopping(tiny_data) -> None:
    train, _ = tiny_data
    seen = []
    det = MVTFlowDetector(**{**TINY, "epochs": 4, "validation_fraction": 0.25, "patience": 1}).fit(
        train, progress=lambda done, total, info: seen.append((done, total, sorted(info)))
    )
    assert 1 <= len(det.history_["val_loss"]) <= 4
    assert seen[0] == (1, 4, ["loss", "val_loss"])


def test_odd_signal_count_detector(make_episodes) -> None:
    train = make_episodes(6, 0, 24, 3, seed=5)
    det = MVTFlowDetector(**{**TINY, "epochs": 1}).fit(train)
    assert det.score(train).shape == (6,)


@pytest.mark.parametrize("bad", [{"kernels": (3, 1)}, {"precision": "fp8"}, {"validation_fraction": 1.0}, {"epochs": 0}])
def test_bad_params(bad) -> None:
    with pytest.raises(ConfigError):
        MVTFlowDetector(**bad)


def test_presets_are_constructor_kwargs() -> None:
    assert set(MVTFlowDetector.presets) >= {"quick", "paper"}
    assert MVTFlowDetector.presets["paper"].params == {}
    d = MVTFlowDetector()
    assert (d.n_blocks, d.scale, d.kernels, d.dilations, d.clamp, d.lr, d.decay_epochs, d.epochs, d.batch_size, d.seed) == (
        4, 2, (13, 1, 1), (2, 1, 1), 1.2, 8e-4, (11, 61), 70, 32, 177
    )
    MVTFlowDetector(**MVTFlowDetector.presets["quick"].params)


# -- FFT path ---------------------------------------------------------------------------------
from vorausad.models.mvt_flow.network import direct_conv1d, fft_conv1d  # noqa: E402


@pytest.mark.parametrize(("k", "d", "block", "t"), [(13, 2, 64, 50), (13, 2, 128, 37), (5, 1, 16, 9), (4, 3, 32, 20)])
def test_fft_conv_matches_direct_conv(k: int, d: int, block: int, t: int) -> None:
    torch.manual_seed(1)
    conv = torch.nn.Conv1d(3, 5, k, dilation=d, padding="same", padding_mode="replicate").double()
    x = torch.randn(2, 3, t, dtype=torch.float64)
    ref = conv(x).transpose(1, 2)  # channel-first nn.Conv1d; the network is time-major
    xt = x.transpose(1, 2).contiguous()
    assert torch.allclose(fft_conv1d(xt, conv.weight, conv.bias, d, block), ref, atol=1e-10)
    assert torch.allclose(direct_conv1d(xt, conv.weight, conv.bias, d), ref, atol=1e-10)


def _reference_nll(flow: MVTFlow, x: torch.Tensor, lengths: list[int]) -> tuple[torch.Tensor, list[torch.Tensor], list[torch.Tensor]]:
    """Per-step NLL written out in the channel-first form of the paper's code: each cycle alone,
    cut to its length, through nn.functional.conv1d with replicate padding. x: (N, T, S) ->
    (NLL (N, T), per cycle z (L, S) and per-element log_jac (L, S)); differentiable."""
    rows, zs, jacs = [], [], []

    def subnet(g: torch.nn.Module, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        for i, conv in enumerate(g.convs):
            k, d = conv.weight.shape[-1], int(conv.dilation[0])
            span = (k - 1) * d
            if k > 1:
                h = torch.nn.functional.pad(h, (span // 2, span - span // 2), mode="replicate")
            h = torch.nn.functional.conv1d(h, conv.weight, conv.bias, dilation=d)
            if i < len(g.convs) - 1:
                h = torch.relu(h)
        return h[:, : g.c_out], h[:, g.c_out :]

    for n, length in enumerate(lengths):
        h = x[n : n + 1, :length].transpose(1, 2)  # (1, S, L)
        log_det = torch.zeros(length, dtype=x.dtype)
        log_jac = torch.zeros_like(h)
        for b in flow.blocks:
            h = h[:, b.perm]
            log_jac = log_jac[:, b.perm]
            x1, x2 = h[:, : b.n1], h[:, b.n1 :]
            s1, t1 = subnet(b.g1, x1)
            s1 = soft_clamp(s1, b.clamp)
            y2 = x2 * torch.exp(s1) + t1
            s2, t2 = subnet(b.g2, y2)
            s2 = soft_clamp(s2, b.clamp)
            y1 = x1 * torch.exp(s2) + t2
            h = torch.cat([y1, y2], dim=1)
            log_jac = log_jac + torch.cat([s2, s1], dim=1)
            log_det = log_det + s1[0].sum(0) + s2[0].sum(0)
        nll = 0.5 * h[0].square().sum(0) - log_det
        rows.append(torch.cat([nll, nll.new_zeros(x.shape[1] - length)]))
        zs.append(h[0].T)
        jacs.append(log_jac[0].T)
    return torch.stack(rows), zs, jacs


@pytest.mark.parametrize("fft", [None, 32])
def test_time_major_flow_matches_the_channel_first_reference(fft: int | None) -> None:
    flow = _random_flow(7, n_blocks=3, n_hidden_layers=1, kernels=(5, 1, 1), dilations=(2, 1, 1)).set_fft(fft)
    x = torch.randn(3, 30, 7, dtype=torch.float64)
    lengths = [30, 21, 9]
    mask = torch.arange(30)[None, :] < torch.tensor(lengths)[:, None]
    x.requires_grad_(True)
    ref, ref_z, ref_jac = _reference_nll(flow, x, lengths)
    out = flow.nll_steps(x, mask)
    assert torch.allclose(out, ref, atol=1e-9)
    params = [x, *flow.parameters()]  # gradients through the permutation's own backward
    weights = torch.randn_like(ref)
    g_ref = torch.autograd.grad((ref * weights).sum(), params)
    g = torch.autograd.grad((out * weights).sum(), params)
    assert all(torch.allclose(a, b, atol=1e-8) for a, b in zip(g, g_ref, strict=True))
    z, log_jac = flow(x, mask)  # element by element, not only summed over the signals
    for n, length in enumerate(lengths):
        assert torch.allclose(z[n, :length], ref_z[n], atol=1e-9)
        assert torch.allclose(log_jac[n, :length], ref_jac[n], atol=1e-9)


def test_permutation_backward_is_the_inverse_gather() -> None:
    from vorausad.models.mvt_flow.network import _permute_last

    perm = torch.randperm(6, generator=torch.Generator().manual_seed(3))
    x = torch.randn(2, 4, 6, dtype=torch.float64, requires_grad=True)
    assert torch.equal(_permute_last(x, perm, torch.argsort(perm)), x[..., perm])
    assert torch.autograd.gradcheck(lambda v: _permute_last(v, perm, torch.argsort(perm)), (x,))


def test_fft_flow_matches_direct_flow_and_gradients() -> None:
    flow = _random_flow(6, n_blocks=2, kernels=(13, 1, 1), dilations=(2, 1, 1))
    x = torch.randn(2, 40, 6, dtype=torch.float64)
    mask = torch.ones(2, 40, dtype=torch.bool)
    mask[1, 30:] = False
    ref = flow.nll_steps(x, mask)
    g_ref = torch.autograd.grad(ref.sum(), list(flow.parameters()))
    flow.set_fft(64)
    out = flow.nll_steps(x, mask)
    g = torch.autograd.grad(out.sum(), list(flow.parameters()))
    assert torch.allclose(out, ref, atol=1e-9)
    assert all(torch.allclose(a, b, atol=1e-8) for a, b in zip(g, g_ref))
    with torch.no_grad():  # cached spectrum, invalidated when the weights change
        assert torch.allclose(flow.nll_steps(x, mask), ref, atol=1e-9)
        for p in flow.parameters():
            p.mul_(0.5)
        new = flow.nll_steps(x, mask)
        flow.set_fft(None)
        assert torch.allclose(new, flow.nll_steps(x, mask), atol=1e-9)


def test_fft_detector_scores_match_direct(fitted, tiny_data, tmp_path) -> None:
    _, test = tiny_data
    fitted.save(tmp_path / "d")
    import json

    meta = json.loads((tmp_path / "d" / "model.json").read_text())
    other = "direct" if fitted.conv == "fft" else "fft"
    meta["params"]["conv"] = other
    (tmp_path / "d" / "model.json").write_text(json.dumps(meta))
    swapped = Detector.load(tmp_path / "d")
    assert swapped.conv == other
    assert np.allclose(swapped.score(test), fitted.score(test), rtol=1e-5)


def test_bf16_only_where_the_cpu_has_bf16_units(tiny_data, monkeypatch) -> None:
    from vorausad.models import _torch

    train, test = tiny_data
    params = {**TINY, "epochs": 1, "precision": "bf16"}
    monkeypatch.setenv("VORAUSAD_BF16", "0")
    _torch.bf16_fast.cache_clear()
    try:
        det = MVTFlowDetector(**params).fit(train)
        assert det.precision_used_ == "fp32"
        ref = MVTFlowDetector(**{**params, "precision": "fp32"}).fit(train)
        assert np.array_equal(det.score(test), ref.score(test))
        monkeypatch.setenv("VORAUSAD_BF16", "1")  # pretend: exercises the autocast path
        _torch.bf16_fast.cache_clear()
        fast = MVTFlowDetector(**params).fit(train)
        assert fast.precision_used_ == "bf16"
        scores = fast.score(test)
        assert np.all(np.isfinite(scores))
        assert np.corrcoef(scores, ref.score(test))[0, 1] > 0.9
    finally:
        monkeypatch.delenv("VORAUSAD_BF16", raising=False)
        _torch.bf16_fast.cache_clear()


def test_gradient_free_sub_batches_give_the_same_scores() -> None:
    flow = _random_flow(5, n_blocks=2, kernels=(5, 1, 1), dilations=(2, 1, 1))
    x = torch.randn(7, 20, 5, dtype=torch.float64)
    mask = torch.arange(20)[None, :] < torch.tensor([20, 3, 17, 20, 9, 1, 12])[:, None]
    ref = flow.nll_steps(x, mask)  # with gradients: one batch
    flow.infer_chunk_steps = 40  # two cycles per sub-batch, the last one alone
    with torch.no_grad():
        out = flow.nll_steps(x, mask)
        assert torch.allclose(out, ref, atol=1e-12)
        flow.infer_chunk_steps = 1  # never less than one cycle
        assert torch.allclose(flow.nll_steps(x, mask), ref, atol=1e-12)
        flow.infer_chunk_steps = 60  # three cycles per sub-batch, no mask
        with torch.enable_grad():
            whole = flow.nll_steps(x).detach()
        assert torch.allclose(flow.nll_steps(x), whole, atol=1e-12)


from vorausad.models.mvt_flow.network import affine_half_step  # noqa: E402


@pytest.mark.parametrize("x_grad", [True, False])
def test_affine_half_step_gradients(x_grad: bool) -> None:
    """The hand-written backward of the fused half-step against finite differences (float64),
    with and without a gradient for x (the first block's input needs none)."""
    gen = torch.Generator().manual_seed(3)
    x = torch.randn(2, 5, 3, dtype=torch.float64, generator=gen).requires_grad_(x_grad)
    h = (2.0 * torch.randn(2, 5, 6, dtype=torch.float64, generator=gen)).requires_grad_()  # s_raw beyond the clamp
    assert torch.autograd.gradcheck(lambda x, h: affine_half_step(x, h, 1.2), (x, h))


def test_affine_half_step_reads_a_bf16_subnet_output_in_the_input_dtype() -> None:
    """Under bf16 autocast the subnet's output stays bf16: y, s and the gradients equal the
    unfused chain on its fp32 copy (y, s and x's gradient in fp32; h's gradient in bf16)."""
    gen = torch.Generator().manual_seed(4)
    x = torch.randn(3, 7, 4, generator=gen, requires_grad=True)
    h = torch.randn(3, 7, 8, generator=gen).to(torch.bfloat16).requires_grad_()
    gy, gs = torch.randn(3, 7, 4, generator=gen), torch.randn(3, 7, 4, generator=gen)
    y, s = affine_half_step(x, h, 1.2)
    assert y.dtype == s.dtype == torch.float32
    gx, gh = torch.autograd.grad((y, s), (x, h), (gy, gs))
    assert gh.dtype == torch.bfloat16
    x_ref, h_ref = x.detach().clone().requires_grad_(), h.detach().float().requires_grad_()
    s_ref = soft_clamp(h_ref[..., :4], 1.2)
    y_ref = x_ref * torch.exp(s_ref) + h_ref[..., 4:]
    gx_ref, gh_ref = torch.autograd.grad((y_ref, s_ref), (x_ref, h_ref), (gy, gs))
    assert torch.allclose(y, y_ref, atol=1e-6) and torch.allclose(s, s_ref, atol=1e-6)
    assert torch.allclose(gx, gx_ref, atol=1e-6)
    assert torch.allclose(gh.float(), gh_ref, rtol=2**-7, atol=1e-6)  # bf16 rounding of the same gradient


def test_cached_low_precision_weights_follow_the_weights() -> None:
    """Gradient-free scoring under bf16 autocast uses cached bf16 weights: the same numbers as
    autocast's own casts (the grad-enabled path), also after the weights change in place."""
    flow = _random_flow(6, n_blocks=2, kernels=(5, 1, 1), dilations=(2, 1, 1)).float()
    x = torch.randn(2, 30, 6)

    def both() -> tuple[torch.Tensor, torch.Tensor]:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            with torch.no_grad():
                cached = flow.nll_steps(x)
            fresh = flow.nll_steps(x).detach()
        return cached, fresh

    cached, fresh = both()
    assert torch.equal(cached, fresh)
    with torch.no_grad():
        for p in flow.parameters():
            p.mul_(1.5)
    cached2, fresh2 = both()
    assert torch.equal(cached2, fresh2) and not torch.equal(cached2, cached)
