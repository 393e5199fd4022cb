"""PointNet++ set abstraction in plain torch: FPS and ball query against brute force."""

import numpy as np
import torch

from policy.encoders.pointnet2 import (
    PointNet2Encoder,
    ball_query,
    farthest_point_sample,
    set_abstraction_indices,
)


def _fps_reference(x: np.ndarray, k: int) -> list[int]:
    chosen = [0]
    d = np.full(len(x), np.inf)
    for _ in range(k - 1):
        d = np.minimum(d, ((x - x[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(np.argmax(d)))
    return chosen


def test_fps_matches_brute_force(rng):
    x = rng.random((2, 300, 3)).astype(np.float32)
    idx = farthest_point_sample(torch.as_tensor(x), 40)
    for b in range(2):
        assert idx[b].tolist() == _fps_reference(x[b].astype(np.float64), 40)


def test_fps_spreads_points_of_two_clusters():
    a = np.zeros((50, 3)) + np.linspace(0, 0.01, 50)[:, None]
    b = a + [1.0, 0.0, 0.0]
    idx = farthest_point_sample(torch.as_tensor(np.concatenate([a, b]))[None].float(), 2)[0]
    assert (idx[0] < 50) != (idx[1] < 50)  # one centroid per cluster


def test_ball_query_returns_neighbours_within_radius(rng):
    x = torch.as_tensor(rng.random((1, 500, 3)), dtype=torch.float32)
    c = x[:, :20]
    idx = ball_query(0.15, 16, x, c)
    assert idx.shape == (1, 20, 16)
    d = torch.linalg.norm(x[0][idx[0]] - c[0][:, None], dim=-1)
    assert torch.all(d <= 0.15 + 1e-6)
    for s in range(20):  # every returned set is the nearest in-ball points (or padding with the nearest)
        inside = torch.nonzero(torch.linalg.norm(x[0] - c[0, s], dim=-1) <= 0.15).flatten()
        got = set(idx[0, s].tolist())
        assert got <= set(inside.tolist())
        assert len(got) == min(16, len(inside))


def _encoder_and_inputs(rng, batch: int):
    """A small seeded encoder and a batch of ``batch`` random clouds [B, 256, 3] with features."""
    torch.manual_seed(0)
    enc = PointNet2Encoder(3, 48, (64, 0.1, 8), (16, 0.2, 8), (16, 32))
    x = torch.as_tensor(rng.random((batch, 256, 3)), dtype=torch.float32)
    return enc, x, torch.rand(batch, 256, 3)


def test_encoder_shapes_and_precomputed_indices_agree(rng):
    enc, x, f = _encoder_and_inputs(rng, 2)
    pos, tok = enc(x, f)
    assert pos.shape == (2, 16, 3) and tok.shape == (2, 16, 48)
    pos2, tok2 = enc(x, f, set_abstraction_indices(x, (64, 0.1, 8), (16, 0.2, 8)))
    assert torch.equal(pos, pos2) and torch.equal(tok, tok2)


def test_encoding_of_a_sample_does_not_depend_on_its_batch(rng):
    enc, x, f = _encoder_and_inputs(rng, 3)
    _, all3 = enc(x, f)
    _, one = enc(x[1:2], f[1:2])
    assert torch.allclose(all3[1:2], one, atol=1e-6)


def test_compiled_fps_gives_the_torch_loops_indices():
    from policy.encoders.pointnet2 import farthest_point_sample, farthest_point_sample_torch

    g = torch.Generator().manual_seed(7)
    x = torch.rand(3, 300, 3, generator=g)
    x[1, 150:] = x[1, :150]  # duplicated points: ties must resolve to the first maximum, as torch.argmax
    for n in (1, 17, 64):
        assert torch.equal(farthest_point_sample(x, n), farthest_point_sample_torch(x, n))
