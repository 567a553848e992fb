"""The traced U-Net of sampling: same results as the eager network, and it follows the weights."""

from __future__ import annotations

import copy

import torch

from lerobot_kadp.policy.traced_inference import TracedInference
from lerobot_kadp.policy.networks.unet import CrossAttentionUNet1D


def network_and_inputs(batch: int = 1) -> tuple[CrossAttentionUNet1D, tuple[torch.Tensor, ...]]:
    torch.manual_seed(0)
    network = CrossAttentionUNet1D(action_dim=25, cond_dim=32, down_dims=(16, 32)).eval()
    inputs = (torch.randn(batch, 8, 25), torch.randint(0, 100, (batch,)), torch.randn(batch, 4, 32))
    return network, inputs


@torch.no_grad()
def test_trace_gives_the_eager_result_for_every_input_shape():
    network, inputs = network_and_inputs()
    traced = TracedInference(network)
    torch.testing.assert_close(traced(*inputs), network(*inputs), rtol=0, atol=1e-5)
    _, larger = network_and_inputs(batch=3)
    torch.testing.assert_close(traced(*larger), network(*larger), rtol=0, atol=1e-5)
    assert len(traced._traces) == 2  # one trace per input signature


@torch.no_grad()
def test_trace_follows_in_place_updates_and_retraces_replaced_parameters():
    network, inputs = network_and_inputs()
    traced = TracedInference(network)
    before = traced(*inputs)
    for parameter in network.parameters():  # what an optimizer step or the weight average does
        parameter.mul_(1.1)
    updated = traced(*inputs)
    assert not torch.allclose(before, updated)
    torch.testing.assert_close(updated, network(*inputs), rtol=0, atol=1e-5)
    replaced = {name: value * 0.5 for name, value in network.state_dict().items()}
    network.load_state_dict(replaced, assign=True)  # new tensors, not an in-place copy
    torch.testing.assert_close(traced(*inputs), network(*inputs), rtol=0, atol=1e-5)


def test_training_and_autograd_run_the_eager_network():
    network, inputs = network_and_inputs()
    traced = TracedInference(network)
    output = traced(*inputs)  # gradients enabled: eager, differentiable
    assert output.requires_grad
    network.train()
    with torch.no_grad():
        traced(*inputs)
    assert traced._traces == {}


def test_a_deep_copy_has_its_own_network():
    network, inputs = network_and_inputs()
    traced = TracedInference(network)
    with torch.no_grad():
        traced(*inputs)
    duplicate = copy.deepcopy(traced)
    assert duplicate.module is not network and duplicate._traces == {}
    with torch.no_grad():
        torch.testing.assert_close(duplicate(*inputs), traced(*inputs), rtol=0, atol=1e-5)


def test_a_network_that_cannot_be_traced_runs_eagerly_with_one_warning(caplog):
    class CountsRows(torch.nn.Module):  # a Python number cannot be a traced output
        def forward(self, x: torch.Tensor) -> int:
            return int(x.shape[0])

    traced = TracedInference(CountsRows().eval())
    with torch.no_grad(), caplog.at_level("WARNING"):
        assert traced(torch.zeros(3, 2)) == 3
        assert traced(torch.zeros(5, 2)) == 5
    assert sum("running it eagerly" in record.message for record in caplog.records) == 1
