"""Inference calls of a network replayed from a TorchScript trace.

A chunk of KADP runs the U-Net ten times at batch 1 with a horizon of 8. At that size a
CPU spends about a third of each call in Python: module dispatch and the interpreter
between a few hundred small operators. A trace records the same operators once and
replays them from C++, with the same weights and the same results (to float rounding).

The trace shares the module's parameter tensors, so in-place updates (an optimizer
step, the weight average, ``load_state_dict``) reach it; a module whose parameters were
replaced (``.to(device)``, ``load_state_dict(assign=True)``) is traced again. Anything
that needs autograd, or a module in training mode, runs eagerly.

PyTorch has deprecated TorchScript in favour of ``torch.compile`` and ``torch.export``,
which compile on first use (tens of seconds on a CPU, once per process and shape). Tracing
takes well under a second; should a PyTorch release drop it, the call falls back to the
eager network with one warning.
"""

from __future__ import annotations

import logging
import warnings

import torch
from torch import Tensor, nn

logger = logging.getLogger(__name__)


class TracedInference:
    """Calls ``module(*inputs)`` through a trace per input signature (shapes, dtypes, devices).

    Not an ``nn.Module`` on purpose: it holds no state of its own to save, and a policy
    that keeps one as an attribute keeps its state dict unchanged.
    """

    def __init__(self, module: nn.Module) -> None:
        self.module = module
        self._traces: dict[tuple, torch.jit.ScriptModule] = {}
        self._parameters_seen: tuple[int, ...] | None = None
        self._failed = False

    def _parameter_identity(self) -> tuple[int, ...]:
        """Where the first parameter lives: ``.to()`` and ``load_state_dict(assign=True)``
        replace every parameter, so the first one tells. Listing all of them cost about
        0.3 ms per call, 3 ms of a chunk."""
        first = next(self.module.parameters(), None)
        return () if first is None else (id(first), first.data_ptr())

    def __call__(self, *inputs: Tensor) -> Tensor:
        if self._failed or self.module.training or torch.is_grad_enabled():
            return self.module(*inputs)
        identity = self._parameter_identity()
        if identity != self._parameters_seen:
            self._traces.clear()
            self._parameters_seen = identity
        key = tuple((tuple(x.shape), x.dtype, x.device) for x in inputs)
        trace = self._traces.get(key)
        if trace is None:
            trace = self._trace(inputs)
            if trace is None:
                return self.module(*inputs)
            self._traces[key] = trace
        return trace(*inputs)

    def _trace(self, inputs: tuple[Tensor, ...]) -> torch.jit.ScriptModule | None:
        try:
            with warnings.catch_warnings():
                # Shape checks become constants of the trace; the key holds the shapes.
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                # PyTorch 2.11 marks TorchScript deprecated; it runs, and a failure falls back.
                warnings.simplefilter("ignore", DeprecationWarning)
                return torch.jit.trace(self.module, inputs, check_trace=False)
        except Exception as error:  # noqa: BLE001  (any failure: fall back to eager, once)
            logger.warning("tracing %s failed (%s); running it eagerly", type(self.module).__name__, error)
            self._failed = True
            return None

    def __deepcopy__(self, memo: dict) -> TracedInference:
        """A copy traces afresh: ScriptModules do not deep-copy, and the copy has its own weights."""
        import copy

        return TracedInference(copy.deepcopy(self.module, memo))

    def __getstate__(self) -> dict:
        return {"module": self.module}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["module"])
