"""State dicts with torchvision's VGG key names and shapes (torchvision is not installed here)."""

from __future__ import annotations

import torch

# torchvision.models.vgg: cfgs['D'] and make_layers(cfg, batch_norm), written out here.
VGG16_CFG = [64, 64, 'M', 128, 128, 'M', 256, 256, 256, 'M', *[512, 512, 512, 'M'] * 2]
VGG19_CFG = [64, 64, 'M', 128, 128, 'M', 256, 256, 256, 256, 'M']  # cfgs['E'], 3 blocks
CLASSIFIER = {'0': (4096, 512 * 7 * 7), '3': (4096, 4096), '6': (1000, 4096)}


def vgg_state(cfg: list, batch_norm: bool) -> dict[str, torch.Tensor]:
    """A state dict with torchvision's VGG key names and shapes, random values."""
    state: dict[str, torch.Tensor] = {}
    index, c_in = 0, 3
    for v in cfg:
        if v == 'M':
            index += 1
            continue
        state[f'features.{index}.weight'] = torch.randn(v, c_in, 3, 3) * 0.05
        state[f'features.{index}.bias'] = torch.randn(v) * 0.1
        if batch_norm:
            state[f'features.{index + 1}.weight'] = torch.rand(v) + 0.5
            state[f'features.{index + 1}.bias'] = torch.randn(v) * 0.1
            state[f'features.{index + 1}.running_mean'] = torch.randn(v) * 0.1
            state[f'features.{index + 1}.running_var'] = torch.rand(v) + 0.5
            state[f'features.{index + 1}.num_batches_tracked'] = torch.tensor(12345)
        index += 3 if batch_norm else 2
        c_in = v
    for name, (rows, cols) in CLASSIFIER.items():
        # The classifier is not used: one stored value broadcast to its shape keeps the file small.
        state[f'classifier.{name}.weight'] = torch.zeros(1, 1).expand(rows, cols)
        state[f'classifier.{name}.bias'] = torch.zeros(1).expand(rows)
    return state
