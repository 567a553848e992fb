"""The point encoder and the cross-attention U-Net: shapes, invariances, learning signal."""

from __future__ import annotations

import pytest
import torch

from lerobot_kadp.policy.networks.point_encoder import PointCloudEncoder, farthest_point_subsample
from lerobot_kadp.policy.networks.unet import CrossAttentionUNet1D


def test_point_encoder_is_order_invariant_and_batched():
    torch.manual_seed(0)
    encoder = PointCloudEncoder(out_dim=32)
    points = torch.randn(2, 3, 100, 3)
    features = encoder(points)
    assert features.shape == (2, 3, 32)
    shuffled = points[:, :, torch.randperm(100)]
    torch.testing.assert_close(encoder(shuffled), features)
    with pytest.raises(ValueError, match=r"\(\.\.\., P, 3\)"):
        encoder(torch.randn(2, 100, 4))


def test_point_encoder_pools_before_its_last_relu_with_the_values_and_gradients_of_pooling_after():
    torch.manual_seed(1)
    encoder = PointCloudEncoder(out_dim=16)
    points = torch.randn(3, 2, 64, 3, requires_grad=True)
    features = encoder(points)
    features.square().sum().backward()
    fast_gradient = points.grad.clone()
    points.grad = None
    reference = encoder.project(encoder.per_point(points).max(dim=-2).values)  # ReLU on every point, then pool
    reference.square().sum().backward()
    assert torch.equal(features, reference)
    torch.testing.assert_close(fast_gradient, points.grad, atol=1e-6, rtol=1e-5)
    assert fast_gradient.abs().sum() > 0


def _weight_gradients(encoder: PointCloudEncoder, features: torch.Tensor) -> list[torch.Tensor]:
    return list(torch.autograd.grad(features.square().sum(), list(encoder.parameters())))


def test_point_encoder_trains_through_its_winning_points_with_every_points_values_and_gradients():
    """With a gradient wanted, only the pooled winners are run with autograd; against the full
    per-point pass the values are the same and the weight gradients equal up to float order, on
    clouds with repeated points (as gym_kadp pads them) and differing winner counts."""
    torch.manual_seed(2)
    encoder = PointCloudEncoder(hidden_dims=(16, 32, 48), out_dim=8)
    points = torch.randn(3, 2, 40, 3)
    points[0, 0, 20:] = points[0, 0, :20]  # every point twice
    points[1, 1, 5:] = points[1, 1, 4]  # five distinct points
    features = encoder(points)
    winners_gradients = _weight_gradients(encoder, features)
    reference = encoder.project(encoder.per_point(points).max(dim=-2).values)
    torch.testing.assert_close(features, reference, atol=1e-6, rtol=1e-6)
    for fast, full in zip(winners_gradients, _weight_gradients(encoder, reference), strict=True):
        torch.testing.assert_close(fast, full, atol=1e-6, rtol=1e-5)
    assert all(g.abs().sum() > 0 for g in winners_gradients)
    with torch.no_grad():  # inference takes the plain pass and agrees
        torch.testing.assert_close(encoder(points), features.detach(), atol=1e-6, rtol=1e-6)


def test_unet_shapes_and_conditioning_matters():
    torch.manual_seed(0)
    net = CrossAttentionUNet1D(action_dim=25, cond_dim=32, down_dims=(32, 64, 128))
    sample = torch.randn(4, 8, 25)
    steps = torch.tensor([0, 10, 50, 99])
    tokens = torch.randn(4, 4, 32)
    out = net(sample, steps, tokens)
    assert out.shape == (4, 8, 25)
    assert not torch.allclose(net(sample, steps, torch.randn(4, 4, 32)), out)
    assert not torch.allclose(net(sample, steps.flip(0), tokens), out)
    with pytest.raises(ValueError, match="divisible"):
        net(torch.randn(1, 6, 25), steps[:1], tokens[:1])


def test_unet_fits_a_conditional_target():
    """A few optimisation steps must reduce the loss: gradients reach every part."""
    torch.manual_seed(0)
    net = CrossAttentionUNet1D(action_dim=6, cond_dim=8, down_dims=(16, 32))
    tokens = torch.randn(16, 2, 8)
    target = tokens.mean(dim=1, keepdim=True).repeat(1, 4, 1)[..., :6]
    noisy = torch.randn(16, 4, 6)
    steps = torch.randint(0, 100, (16,))
    optimizer = torch.optim.Adam(net.parameters(), lr=3e-3)
    first = None
    for _ in range(60):
        loss = torch.nn.functional.mse_loss(net(noisy, steps, tokens), target)
        first = loss.item() if first is None else first
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert loss.item() < 0.3 * first


def test_farthest_point_subsample_keeps_a_spread_subset_of_the_cloud():
    generator = torch.Generator().manual_seed(0)
    clouds = torch.rand(2, 3, 500, 3, generator=generator)
    thinned = farthest_point_subsample(clouds, 64)
    assert thinned.shape == (2, 3, 64, 3)
    for original, subset in zip(clouds.reshape(-1, 500, 3), thinned.reshape(-1, 64, 3)):
        assert (subset[:, None] == original[None]).all(-1).any(-1).all()  # every kept point is an input point
        spread = torch.pdist(subset).min()
        random_subset = original[torch.randperm(500, generator=generator)[:64]]
        assert spread > torch.pdist(random_subset).min()  # farther apart than a random pick
    # Thinning a thinned cloud again keeps a subset of it.
    again = farthest_point_subsample(thinned[0, 0], 16)
    assert (again[:, None] == thinned[0, 0][None]).all(-1).any(-1).all()
    small = torch.rand(10, 3)
    assert farthest_point_subsample(small, 64) is small


@pytest.mark.parametrize("cond_dim", [64, 32])
def test_cross_attention_computes_what_torch_multihead_attention_does(cond_dim):
    from lerobot_kadp.policy.networks.unet import CrossAttention

    torch.manual_seed(0)
    ours = CrossAttention(64, cond_dim, heads=4)
    reference = torch.nn.MultiheadAttention(64, 4, kdim=cond_dim, vdim=cond_dim, batch_first=True)
    with torch.no_grad():
        key, value = ours.key_value.weight.split(64)
        if cond_dim == 64:
            reference.in_proj_weight.copy_(torch.cat([ours.query.weight, key, value]))
        else:
            reference.q_proj_weight.copy_(ours.query.weight)
            reference.k_proj_weight.copy_(key)
            reference.v_proj_weight.copy_(value)
        reference.in_proj_bias.copy_(torch.cat([ours.query.bias, ours.key_value.bias]))
        reference.out_proj.weight.copy_(ours.out.weight)
        reference.out_proj.bias.copy_(ours.out.bias)
    x, tokens = torch.randn(3, 8, 64), torch.randn(3, 4, cond_dim)
    expected, _ = reference(x, tokens, tokens, need_weights=False)
    torch.testing.assert_close(ours(x, tokens), expected, atol=1e-5, rtol=1e-5)
    assert torch.all(ours.query.bias == 0) and torch.all(ours.out.bias == 0)  # initialised like it, too


CONVOLUTIONS = [
    # (ours, torch's, kernel, stride, padding, output padding (transposed only), steps)
    ("MatmulConv1d", torch.nn.Conv1d, 5, 1, 2, None, 8),
    ("MatmulConv1d", torch.nn.Conv1d, 5, 1, 2, None, 2),
    ("MatmulConv1d", torch.nn.Conv1d, 3, 2, 1, None, 8),
    ("MatmulConv1d", torch.nn.Conv1d, 1, 1, 0, None, 4),
    ("MatmulConvTranspose1d", torch.nn.ConvTranspose1d, 4, 2, 1, 0, 2),  # the U-Net's upsampling
    ("MatmulConvTranspose1d", torch.nn.ConvTranspose1d, 4, 2, 1, 0, 4),
    ("MatmulConvTranspose1d", torch.nn.ConvTranspose1d, 3, 2, 1, 1, 5),
    ("MatmulConvTranspose1d", torch.nn.ConvTranspose1d, 5, 1, 0, 0, 3),
]


@pytest.mark.parametrize(("ours_name", "torch_class", "kernel", "stride", "padding", "output_padding", "steps"),
                         CONVOLUTIONS)
def test_matmul_convolutions_compute_what_torch_convolutions_compute(
    ours_name, torch_class, kernel, stride, padding, output_padding, steps
):
    """Same output and gradients as torch's module with the same weights, so checkpoints carry over."""
    from lerobot_kadp.policy.networks import unet

    extra = {} if output_padding is None else {"output_padding": output_padding}
    torch.manual_seed(0)
    ours = getattr(unet, ours_name)(12, 20, kernel, stride=stride, padding=padding, **extra)
    reference = torch_class(12, 20, kernel, stride=stride, padding=padding, **extra)
    reference.load_state_dict(ours.state_dict())
    x = torch.randn(3, 12, steps, requires_grad=True)
    x_reference = x.detach().clone().requires_grad_(True)
    out, expected = ours(x), reference(x_reference)
    assert out.shape == expected.shape
    torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-5)
    weights = torch.randn_like(out)
    (out * weights).sum().backward()
    (expected * weights).sum().backward()
    torch.testing.assert_close(x.grad, x_reference.grad, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(ours.weight.grad, reference.weight.grad, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(ours.bias.grad, reference.bias.grad, rtol=1e-5, atol=1e-5)
