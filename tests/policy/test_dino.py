"""DINOv2 per-point features on a tiny randomly initialised Dinov2Config."""

import pytest
import torch

transformers = pytest.importorskip("transformers")

from policy.encoders.dino import DinoPointFeatures


def _tiny():
    cfg = transformers.Dinov2Config(hidden_size=24, num_hidden_layers=1, num_attention_heads=2, intermediate_size=48,
                                    patch_size=14, image_size=56)
    torch.manual_seed(0)
    return DinoPointFeatures(config=cfg)


def _camera(B=1, V=1, f=50.0, W=84, H=56):
    K = torch.tensor([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]]).expand(B, V, 3, 3)
    E = torch.eye(4).expand(B, V, 4, 4).clone()  # camera at the origin looking along +z
    return K, E


def test_point_feature_is_the_patch_feature_at_its_pixel():
    enc = _tiny()
    rgb = torch.rand(1, 1, 56, 84, 3)
    K, E = _camera()
    # a point projecting onto the centre of patch (row 1, col 2): pixel (u, v) = (2.5 * 14, 1.5 * 14)
    u, v, z = 35.0, 21.0, 0.8
    pt = torch.tensor([[[(u - 42) * z / 50, (v - 28) * z / 50, z]]])
    out = enc({"points": pt, "rgb": rgb, "intrinsics": K, "extrinsics": E})
    patches = enc.patch_features(rgb)
    assert out.shape == (1, 1, 24)
    assert torch.allclose(out[0, 0], patches[0, :, 1, 2], atol=1e-5)


def test_views_are_fused_by_depth_consistency_and_visibility():
    enc = _tiny()
    rgb = torch.rand(1, 2, 56, 84, 3)
    K, E = _camera(V=2)
    pt = torch.tensor([[[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])  # the second is behind both cameras
    depth = torch.ones(1, 2, 56, 84)
    depth[0, 1] = 3.0  # view 1 sees a surface 2 m behind the point: weight ~ 0
    out = enc({"points": pt, "rgb": rgb, "intrinsics": K, "extrinsics": E, "depth": depth})
    only0 = enc({"points": pt, "rgb": rgb[:, :1], "intrinsics": K[:, :1], "extrinsics": E[:, :1]})
    assert torch.allclose(out[0, 0], only0[0, 0], atol=1e-5)
    assert torch.all(out[0, 1] == 0)  # seen by no camera


def test_network_with_dino_features_from_a_local_checkpoint(tmp_path, syn_episodes):
    from _policy_helpers import fitted_net, make_batch, small_config

    _tiny().model.save_pretrained(tmp_path / "dino")  # a randomly initialised tiny DINOv2 on disk
    cfg = small_config(feature="dino", dino_path=str(tmp_path / "dino"))
    net = fitted_net(cfg, syn_episodes)
    assert net.dino.dim == 24 and not any(p.requires_grad for p in net.dino.parameters())
    b = make_batch(small_config(), syn_episodes, idx=(0, 5))  # the camera inputs are added below
    K, E = _camera(B=2)
    E = E.clone()
    E[..., :3, 3] = torch.tensor([0.45, 0.0, -1.0])  # 1 m in front of the table, looking along +z
    b.update({"rgb": torch.rand(2, 1, 56, 84, 3), "intrinsics": K, "extrinsics": E})
    L = net(b)
    assert torch.isfinite(L["loss"])
    L["loss"].backward()
    assert net.scene_enc.sa1.mlp[0].weight.grad is not None
