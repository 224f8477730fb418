"""Rebuild a trainable CueNet from an exported ONNX model, so that training can continue from a shipped model
whose checkpoints are gone.

The export folds every batch norm into the convolution before it (weights W', bias b'). The rebuilt network keeps
W' in the convolution and turns its batch norm into a pass-through plus b', then re-measures each convolution's
output statistics (mean m, variance v per channel) on sample inputs: running statistics (m, v), scale sqrt(v + eps)
and shift b' + m give the exported function exactly in evaluation mode, and about the same in training mode, where
a batch's own statistics replace (m, v).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from grasp.learning.model import CueNet


def _conv_initialisers(path: Path) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """(weight, bias) of every Conv node of the ONNX graph, in the graph's order."""
    import onnx
    from onnx import numpy_helper

    graph = onnx.load(str(path)).graph
    values = {item.name: np.array(numpy_helper.to_array(item)) for item in graph.initializer}
    convs = []
    for node in graph.node:
        if node.op_type == "Conv":
            weight = values[node.input[1]]
            bias = values[node.input[2]] if len(node.input) > 2 and node.input[2] else None
            convs.append((weight, bias))
    return convs


def _convs_in_call_order(model: CueNet, example: torch.Tensor) -> list[nn.Conv2d]:
    """The model's convolutions in the order its forward pass calls them (the order the export wrote them)."""
    called: list[nn.Conv2d] = []
    hooks = [module.register_forward_hook(lambda m, _i, _o: called.append(m))
             for module in model.modules() if isinstance(module, nn.Conv2d)]
    with torch.no_grad():
        model(example)
    for hook in hooks:
        hook.remove()
    return called


def _batch_norm_after(model: CueNet) -> dict[nn.Conv2d, nn.BatchNorm2d]:
    """Each convolution that a batch norm follows in its Sequential, with that batch norm."""
    pairs = {}
    for module in model.modules():
        if isinstance(module, nn.Sequential):
            children = list(module)
            for first, second in zip(children, children[1:]):
                if isinstance(first, nn.Conv2d) and isinstance(second, nn.BatchNorm2d):
                    pairs[first] = second
    return pairs


def cuenet_from_onnx(path, sample_inputs: torch.Tensor) -> CueNet:
    """A CueNet in training mode that computes what the ONNX model at path computes. sample_inputs (N x 5 x H x W,
    H and W multiples of 32) are frames like the training frames, used to measure the per-channel statistics of
    each convolution's output. Raises ValueError when the ONNX graph is not a CueNet."""
    path = Path(path)
    convs = _conv_initialisers(path)
    if not convs:
        raise ValueError(f"{path}: no convolution in the ONNX graph")
    width = convs[1][0].shape[0]
    model = CueNet(width).eval()
    example = sample_inputs[:1]
    order = _convs_in_call_order(model, example)
    if len(order) != len(convs) or any(tuple(c.weight.shape) != w.shape for c, (w, _b) in zip(order, convs)):
        raise ValueError(f"{path}: the ONNX graph is not a CueNet of width {width}")
    norms = _batch_norm_after(model)
    shifts = {}
    with torch.no_grad():
        for conv, (weight, bias) in zip(order, convs):
            conv.weight.copy_(torch.from_numpy(weight))
            norm = norms.get(conv)
            if norm is None:
                conv.bias.copy_(torch.from_numpy(bias))
                continue
            shifts[norm] = torch.from_numpy(bias if bias is not None else np.zeros(weight.shape[0], np.float32))
            norm.weight.fill_(1.0)
            norm.bias.copy_(shifts[norm])
            norm.running_mean.zero_()
            norm.running_var.fill_(1.0 - norm.eps)
    statistics = {}

    def measure(conv, _inputs, output):
        statistics[norms[conv]] = (output.mean((0, 2, 3)), output.var((0, 2, 3), unbiased=False))

    hooks = [conv.register_forward_hook(measure) for conv in norms]
    with torch.no_grad():
        model(sample_inputs)
        for norm, (mean, variance) in statistics.items():
            norm.running_mean.copy_(mean)
            norm.running_var.copy_(variance)
            norm.weight.copy_(torch.sqrt(variance + norm.eps))
            norm.bias.copy_(shifts[norm] + mean)
    for hook in hooks:
        hook.remove()
    return model.train()
