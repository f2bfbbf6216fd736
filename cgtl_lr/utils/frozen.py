"""A network's inference as a frozen TorchScript graph, rebuilt whenever its weights change.

`torch.jit.freeze` + `optimize_for_inference` fuse a frozen trunk's convolutions with what
follows them (ReLU, the residual add) and drop Python's per-layer overhead: ARE-Net's two
ResNet-18 trunks at 112 px gave the same bfloat16 features 20 % faster on the 2-vCPU Xeon.
Only for inference: with gradients, or in train mode, the eager module runs.
"""

from __future__ import annotations

import itertools
import warnings

import torch
from torch import nn


class FrozenGraph:
    """Calls `forward` (a bound method of `module`, the eager computation) through a frozen
    trace of it, traced again when the module's weights, buffers or the input shapes change.
    Not an nn.Module: it is no part of the module's state (nothing saved, nothing copied)."""

    def __init__(self, module: nn.Module, forward):
        self.module, self.forward = module, forward
        self.key = None
        self.graph = None

    def __deepcopy__(self, memo):  # a copied (or pickled) module traces its own graph
        return None

    def __reduce__(self):
        return _none, ()

    def _key(self, inputs) -> tuple:
        tensors = list(itertools.chain(self.module.parameters(), self.module.buffers()))
        return (tuple([t._version for t in tensors]), tuple([t.data_ptr() for t in tensors]),
                tuple((x.shape, x.dtype, x.device, x.is_contiguous(memory_format=torch.channels_last))
                      for x in inputs))

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        key = self._key(inputs)
        if key != self.key:
            wrapper = _Eager(self.forward)
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # (the trace fixes the input's shape: it is in the key)
                plain = [x.clone() for x in inputs]  # (inference-mode tensors cannot be traced)
                traced = torch.jit.trace(wrapper.eval(), tuple(plain), check_trace=False)
                self.graph = torch.jit.optimize_for_inference(torch.jit.freeze(traced))
            self.key = key
        return self.graph(*inputs)


def _none() -> None:
    return None


class _Eager(nn.Module):
    """The traced module: the eager computation of a bound method."""

    def __init__(self, forward):
        super().__init__()
        self.owner = forward.__self__  # (registered, so the trace sees its weights)
        self.name = forward.__name__

    def forward(self, *inputs):
        return getattr(self.owner, self.name)(*inputs)
