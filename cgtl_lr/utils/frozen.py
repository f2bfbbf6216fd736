"""A network's inference as a frozen TorchScript graph, rebuilt whenever its weights change.

On a CPU the frozen graph runs through oneDNN Graph (`torch.jit.enable_onednn_fusion`): it
packs the weights once, in the layout its kernels read, and fuses each convolution with what
follows it (ReLU, the residual add). ARE-Net's two bfloat16 ResNet-18 trunks at 112 px took
3.2-3.4 ms a heightmap against 12.7-13.2 ms with `optimize_for_inference` (eager 14.2 ms). The
eager path re-lays-out 28 MB of 512-channel weights at every call, for 4 x 4 outputs. The
features are as close to float32's: a relative error of 0.73 % against 0.78 % (2-vCPU Xeon,
2026-12-15). Where oneDNN Graph cannot take a graph, `optimize_for_inference` runs it as before.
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

    def __init__(self, module: nn.Module, forward, onednn: bool = True):
        self.module, self.forward = module, forward
        self.onednn = onednn  # oneDNN Graph on a CPU (the module docstring)
        self.key = None
        self.graph = None
        self.tensors: list[torch.Tensor] = []
        self.fused = False  # whether the graph runs through oneDNN Graph

    def __deepcopy__(self, memo):  # a copied (or pickled) module traces its own graph
        return None

    def __reduce__(self):
        return _none, ()

    def _key(self, inputs) -> tuple:
        # the module's tensors, collected when it was traced (walking its modules every call
        # took 2 ms of a decision); a weight loaded or moved changes their versions or storage
        tensors = self.tensors if self.graph is not None else self._collect()
        return (tuple([t._version for t in tensors]), tuple([t.data_ptr() for t in tensors]),
                tuple((x.shape, x.dtype, x.device, x.is_contiguous(memory_format=torch.channels_last))
                      for x in inputs))

    def _collect(self) -> list[torch.Tensor]:
        return list(itertools.chain(self.module.parameters(), self.module.buffers()))

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        key = self._key(inputs)
        if key != self.key:
            self.tensors = self._collect()
            key = self._key(inputs)
            wrapper = _Eager(self.forward)
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # (the trace fixes the input's shape: it is in the key)
                plain = [x.clone() for x in inputs]  # (inference-mode tensors cannot be traced)
                traced = torch.jit.trace(wrapper.eval(), tuple(plain), check_trace=False)
                self.graph, self.fused = None, False
                if self.onednn and all(x.device.type == "cpu" for x in inputs):
                    self.graph = _fused(traced, plain)
                    self.fused = self.graph is not None
                if self.graph is None:
                    self.graph = torch.jit.optimize_for_inference(torch.jit.freeze(traced))
            self.key = key
        return self.graph(*inputs)


def _fused(traced, inputs) -> torch.jit.ScriptModule | None:
    """`traced` frozen and compiled by oneDNN Graph, or None where it cannot take it. The
    fusion happens in the graph's first runs (the profiling executor's): the setting is on for
    those alone, so that no other TorchScript in the process changes."""
    was = torch.jit.onednn_fusion_enabled()
    torch.jit.enable_onednn_fusion(True)
    try:
        graph = torch.jit.freeze(traced)
        for _ in range(3):  # profiled, then optimised: the plan every later call runs
            graph(*inputs)
        return graph
    except RuntimeError:  # an op oneDNN Graph does not have ("could not add op to the graph")
        return None
    finally:
        torch.jit.enable_onednn_fusion(was)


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
