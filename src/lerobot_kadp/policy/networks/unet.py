"""A conditional 1D U-Net over action chunks, conditioned by cross-attention.

KADP conditions on the observation through cross-attention rather than FiLM (Section
IV-C): every residual block lets its temporal features attend to the observation tokens
(one per encoded point cloud and per encoded robot state and observation step), while
the diffusion step enters as a sinusoidal embedding added to the features.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn


class SinusoidalEmbedding(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, timesteps: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        frequencies = torch.exp(-math.log(10000) * torch.arange(half, device=timesteps.device) / max(half - 1, 1))
        angles = timesteps.float()[:, None] * frequencies[None]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


def _computes_as_matmul(conv: nn.Conv1d | nn.ConvTranspose1d, x: torch.Tensor) -> bool:
    """Whether the matrix-product form applies: a 3-D CPU input, no groups, no dilation, zero padding
    given as numbers (other cases run torch's own kernel)."""
    return (
        x.device.type == "cpu" and x.ndim == 3 and conv.groups == 1 and conv.dilation == (1,)
        and conv.padding_mode == "zeros" and not isinstance(conv.padding, str)
    )


class MatmulConv1d(nn.Conv1d):
    """``nn.Conv1d`` computed on the CPU as one matrix product of the unfolded input.

    The U-Net's sequences are short (the horizon, 8, halved down to 2 steps) and its
    channels wide; for its wide layers PyTorch's CPU convolution measured 2-3x slower than
    the equivalent GEMM (256 channels over 2 steps, forward and backward, at batch 1 and
    16); for the narrow ones the GEMM is about even at batch 16 and a few microseconds
    slower at batch 1. Parameters, initialisation and results are ``nn.Conv1d``'s, so
    checkpoints do not depend on which computes them; other devices and settings use the
    native kernel.

    ``forward`` keeps ``nn.Conv1d``'s (B, C, T) contract; the U-Net calls
    :meth:`forward_time_major`, on (B, T, C), where the unfolded windows are already in the
    weight's (C, K) order and the product needs no transposition on either side.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not _computes_as_matmul(self, x):
            return super().forward(x)
        return self.forward_time_major(x.transpose(1, 2)).transpose(1, 2)

    def forward_time_major(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, C_in) -> (B, T_out, C_out): the same convolution, time before channels."""
        if not _computes_as_matmul(self, x):
            return super().forward(x.transpose(1, 2)).transpose(1, 2)
        batch, _, channels = x.shape
        (kernel,), (stride,), (padding,) = self.kernel_size, self.stride, self.padding
        weight = self.weight.reshape(self.out_channels, channels * kernel)
        if kernel == 1 and stride == 1 and padding == 0:
            return F.linear(x, weight, self.bias)
        windows = F.pad(x, (0, 0, padding, padding)).unfold(1, kernel, stride)  # (B, T_out, C, K)
        return F.linear(windows.reshape(batch, windows.shape[1], channels * kernel), weight, self.bias)


class MatmulConvTranspose1d(nn.ConvTranspose1d):
    """``nn.ConvTranspose1d`` computed on the CPU as one matrix product and a col2im sum.

    The U-Net's upsampling layers double sequences of 2 and 4 steps; there PyTorch's CPU
    transposed convolution spends most of its time setting up the kernel (measured about
    1.5x the matrix product and ``F.fold``, forward and backward at batch 16). Every input
    step is multiplied by the whole kernel at once, and ``F.fold`` adds each product into
    the output steps it reaches. Parameters, initialisation and results are
    ``nn.ConvTranspose1d``'s (up to the order of float sums); other devices and settings use
    the native kernel. ``forward`` keeps the (B, C, T) contract, :meth:`forward_time_major`
    reads and returns (B, T, C).
    """

    def forward(self, x: torch.Tensor, output_size: list[int] | None = None) -> torch.Tensor:
        if output_size is not None or not _computes_as_matmul(self, x):
            return super().forward(x, output_size)
        return self.forward_time_major(x.transpose(1, 2)).transpose(1, 2)

    def forward_time_major(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, C_in) -> (B, T_out, C_out): the same transposed convolution, time before channels."""
        if not _computes_as_matmul(self, x):
            return super().forward(x.transpose(1, 2)).transpose(1, 2)
        _, steps, channels = x.shape
        (kernel,), (stride,), (padding,), (extra,) = self.kernel_size, self.stride, self.padding, self.output_padding
        products = F.linear(x, self.weight.reshape(channels, -1).t())  # (B, T, C_out * K), K fastest
        full = (steps - 1) * stride + kernel + extra
        out = F.fold(products.transpose(1, 2), (1, full), (1, kernel), stride=(1, stride)).squeeze(2)
        out = out[..., padding : full - padding].transpose(1, 2)
        return out if self.bias is None else out + self.bias


def group_norm_time_major(norm: nn.GroupNorm, x: torch.Tensor) -> torch.Tensor:
    """``norm`` over the channels of a (B, T, C) tensor, returned as a contiguous (B, T, C).

    PyTorch's CPU group norm is fastest, forward and backward, on a contiguous (B, C, T)
    input; the two small copies cost less than its channels-last path (measured about 2x
    slower in backward), and a contiguous result keeps the Mish after it vectorised (a
    transposed view made its backward about 7x slower).
    """
    normed = F.group_norm(x.transpose(1, 2).contiguous(), norm.num_groups, norm.weight, norm.bias, norm.eps)
    return normed.transpose(1, 2).contiguous()


class ConvGroupNormMish(nn.Sequential):
    """Convolution, group norm and Mish over (B, T, C) activations (keys ``0.``, ``1.``, ``2.``)."""

    def __init__(self, channels_in: int, channels_out: int, kernel: int, groups: int) -> None:
        super().__init__(
            MatmulConv1d(channels_in, channels_out, kernel, padding=kernel // 2),
            nn.GroupNorm(groups, channels_out),
            nn.Mish(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, C_in) -> (B, T, C_out)."""
        conv, norm, activation = self
        return activation(group_norm_time_major(norm, conv.forward_time_major(x)))


class CrossAttention(nn.Module):
    """Multi-head attention of temporal features (queries) over observation tokens.

    Written out with one fused key/value projection and PyTorch's fused attention kernel:
    with a horizon of 8 and a handful of tokens the work is tiny, and on a CPU the number
    of operator calls, not the arithmetic, sets the latency of a denoising step.
    """

    def __init__(self, channels: int, cond_dim: int, heads: int) -> None:
        super().__init__()
        if channels % heads:
            raise ValueError(f"attention width {channels} must be divisible by heads={heads}")
        self.heads = heads
        self.query = nn.Linear(channels, channels)
        self.key_value = nn.Linear(cond_dim, 2 * channels)
        self.out = nn.Linear(channels, channels)
        self._init_like_multihead_attention(channels, cond_dim)

    def _init_like_multihead_attention(self, channels: int, cond_dim: int) -> None:
        """The initialisation of ``torch.nn.MultiheadAttention``: Xavier-uniform projections, zero biases.

        PyTorch draws one Xavier matrix for the stacked query/key/value projections when
        the key width equals the query width, and one per projection otherwise; matching it
        keeps the training dynamics of the standard module.
        """
        with torch.no_grad():
            if cond_dim == channels:
                stacked = torch.empty(3 * channels, channels)
                nn.init.xavier_uniform_(stacked)
                self.query.weight.copy_(stacked[:channels])
                self.key_value.weight.copy_(stacked[channels:])
            else:
                nn.init.xavier_uniform_(self.query.weight)
                key, value = torch.empty(channels, cond_dim), torch.empty(channels, cond_dim)
                nn.init.xavier_uniform_(key)
                nn.init.xavier_uniform_(value)
                self.key_value.weight.copy_(torch.cat([key, value]))
            for bias in (self.query.bias, self.key_value.bias, self.out.bias):
                bias.zero_()

    def forward(self, x: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """x (B, T, C), tokens (B, L, cond_dim) -> (B, T, C)."""
        batch, steps, channels = x.shape
        head_dim = channels // self.heads
        query = self.query(x).view(batch, steps, self.heads, head_dim).transpose(1, 2)
        key, value = self.key_value(tokens).view(batch, -1, 2, self.heads, head_dim).permute(2, 0, 3, 1, 4)
        attended = F.scaled_dot_product_attention(query, key, value)
        return self.out(attended.transpose(1, 2).reshape(batch, steps, channels))


class CrossAttentionResidualBlock(nn.Module):
    """Two convolutions, the step embedding added in between, then cross-attention.

    Activations are (B, T, C) throughout: the convolutions, the norms and the attention all
    read them in that layout, so no block transposes its features.
    """

    def __init__(self, channels_in: int, channels_out: int, cond_dim: int, step_dim: int,
                 kernel: int = 5, groups: int = 8, heads: int = 4) -> None:
        super().__init__()
        self.first = ConvGroupNormMish(channels_in, channels_out, kernel, groups)
        self.second = ConvGroupNormMish(channels_out, channels_out, kernel, groups)
        self.step = nn.Sequential(nn.Mish(), nn.Linear(step_dim, channels_out))
        self.norm = nn.LayerNorm(channels_out)
        self.attention = CrossAttention(channels_out, cond_dim, heads)
        self.skip = MatmulConv1d(channels_in, channels_out, 1) if channels_in != channels_out else nn.Identity()

    def forward(self, x: torch.Tensor, step: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """x (B, T, C_in), step (B, step_dim), tokens (B, L, cond_dim) -> (B, T, C_out)."""
        h = self.first(x) + self.step(step)[:, None, :]
        h = self.second(h)
        h = h + self.attention(self.norm(h), tokens)
        return h + (x if isinstance(self.skip, nn.Identity) else self.skip.forward_time_major(x))


class CrossAttentionUNet1D(nn.Module):
    """(B, T, action_dim) noisy chunk + step (B,) + tokens (B, L, cond_dim) -> (B, T, action_dim).

    ``T`` must be divisible by 2 ** (len(down_dims) - 1).
    """

    def __init__(self, action_dim: int, cond_dim: int, down_dims: tuple[int, ...] = (64, 128, 256),
                 step_dim: int = 64, kernel: int = 5, groups: int = 8, heads: int = 4) -> None:
        super().__init__()
        self.step_embedding = nn.Sequential(
            SinusoidalEmbedding(step_dim), nn.Linear(step_dim, 4 * step_dim), nn.Mish(), nn.Linear(4 * step_dim, step_dim)
        )
        block = lambda c_in, c_out: CrossAttentionResidualBlock(  # noqa: E731
            c_in, c_out, cond_dim, step_dim, kernel, groups, heads
        )
        widths = [action_dim, *down_dims]
        self.down = nn.ModuleList()
        for index, (c_in, c_out) in enumerate(zip(widths[:-1], widths[1:])):
            last = index == len(down_dims) - 1
            self.down.append(nn.ModuleList([
                block(c_in, c_out), block(c_out, c_out),
                nn.Identity() if last else MatmulConv1d(c_out, c_out, 3, stride=2, padding=1),
            ]))
        self.middle = nn.ModuleList([block(down_dims[-1], down_dims[-1]), block(down_dims[-1], down_dims[-1])])
        self.up = nn.ModuleList()
        reversed_dims = list(reversed(down_dims))
        for index, (c_in, c_out) in enumerate(zip(reversed_dims[:-1], reversed_dims[1:])):
            self.up.append(nn.ModuleList([
                block(2 * c_in, c_out), block(c_out, c_out),
                MatmulConvTranspose1d(c_out, c_out, 4, stride=2, padding=1),
            ]))
        self.head = nn.Sequential(ConvGroupNormMish(down_dims[0], down_dims[0], kernel, groups),
                                  MatmulConv1d(down_dims[0], action_dim, 1))
        self.downsampling = 2 ** (len(down_dims) - 1)

    def forward(self, sample: torch.Tensor, timesteps: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        if sample.shape[1] % self.downsampling:
            raise ValueError(f"horizon {sample.shape[1]} must be divisible by {self.downsampling}")
        step = self.step_embedding(timesteps)
        x = sample  # (B, T, C) from here to the head: time before channels
        skips = []
        for first, second, downsample in self.down:
            x = second(first(x, step, tokens), step, tokens)
            skips.append(x)
            x = x if isinstance(downsample, nn.Identity) else downsample.forward_time_major(x)
        for block in self.middle:
            x = block(x, step, tokens)
        for first, second, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=-1)
            x = second(first(x, step, tokens), step, tokens)
            x = upsample.forward_time_major(x)
        features, out = self.head
        return out.forward_time_major(features(x))
