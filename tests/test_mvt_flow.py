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
