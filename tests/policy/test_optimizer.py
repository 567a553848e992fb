"""KADP's optimizer preset: the paper's AdamW, on PyTorch's fused kernel where it can be."""

from __future__ import annotations

import torch

from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.policy.optimizer import KADPAdamWConfig


def _network(seed: int) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.LayerNorm(16), torch.nn.Linear(16, 3))


def _train(network: torch.nn.Module, optimizer: torch.optim.Optimizer, steps: int = 5) -> None:
    generator = torch.Generator().manual_seed(0)
    for _ in range(steps):
        x = torch.randn(8, 5, generator=generator)
        loss = network(x).pow(2).mean()
        loss.backward()
        optimizer.step()
        optimizer.zero_grad()


def test_preset_carries_the_paper_hyper_parameters_and_uses_the_fused_kernel_on_cpu():
    config = KADPConfig(device="cpu", optimizer_lr=3e-4)
    preset = config.get_optimizer_preset()
    assert isinstance(preset, KADPAdamWConfig) and preset.type == "kadp_adamw"
    assert (preset.lr, preset.weight_decay, tuple(preset.betas)) == (3e-4, 1e-6, (0.95, 0.999))
    optimizer = preset.build(_network(0).parameters())
    assert isinstance(optimizer, torch.optim.AdamW) and optimizer.defaults["fused"] is True


def test_fused_steps_match_the_plain_adamw_loop():
    fused_net, plain_net = _network(1), _network(1)
    preset = KADPAdamWConfig(lr=1e-2, betas=(0.95, 0.999), eps=1e-8, weight_decay=1e-6)
    _train(fused_net, preset.build(fused_net.parameters()))
    _train(plain_net, torch.optim.AdamW(plain_net.parameters(), lr=1e-2, betas=(0.95, 0.999), eps=1e-8,
                                        weight_decay=1e-6, foreach=False))
    for fused, plain in zip(fused_net.parameters(), plain_net.parameters(), strict=True):
        torch.testing.assert_close(fused, plain, rtol=1e-5, atol=1e-6)
    changed = any(not torch.equal(p, q) for p, q in zip(fused_net.parameters(), _network(1).parameters()))
    assert changed


def test_parameters_the_kernel_cannot_take_fall_back_to_the_loop():
    double = torch.nn.Parameter(torch.zeros(3, dtype=torch.float64))
    meta = torch.nn.Parameter(torch.zeros(3, device="meta"))
    preset = KADPAdamWConfig(lr=1e-3)
    assert preset.build([double]).defaults["fused"] is True  # float64 on CPU is fusable
    assert preset.build([{"params": [meta]}]).defaults["fused"] is False
    assert KADPAdamWConfig(lr=1e-3, fused=False).build([double]).defaults["fused"] is False
