"""The multi-object RoTri aggregator: permutation invariance, masking, single-object identity."""

import torch

from policy.rotri_aggregator import RoTriAggregator


def _agg():
    torch.manual_seed(0)
    a = RoTriAggregator(48, 2, 1).eval()
    torch.nn.init.normal_(a.out.weight, std=0.1)  # non-trivial correction
    return a


def test_permutation_invariant_over_objects():
    a = _agg()
    r = torch.randn(2, 4, 21)
    mask = torch.tensor([[True, True, True, False], [True, True, True, True]])
    perm = torch.tensor([2, 0, 1, 3])
    out = a(r, mask)
    assert out.shape == (2, 21)
    assert torch.allclose(out[0], a(r[:, perm], mask[:, perm])[0], atol=1e-5)
    perm2 = torch.tensor([3, 1, 0, 2])
    assert torch.allclose(out[1], a(r[:, perm2], mask[:, perm2])[1], atol=1e-5)


def test_missing_objects_are_ignored():
    a = _agg()
    r = torch.randn(1, 4, 21)
    mask = torch.tensor([[True, True, False, False]])
    r2 = r.clone()
    r2[:, 2:] = torch.randn(1, 2, 21) * 10
    assert torch.allclose(a(r, mask), a(r2, mask), atol=1e-5)


def test_single_object_passes_through():
    a = _agg()
    r = torch.randn(3, 4, 21)
    mask = torch.tensor([[True, False, False, False]] * 3)
    assert torch.allclose(a(r, mask), r[:, 0])
