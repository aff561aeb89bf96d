"""SegNet and Bayesian SegNet: VGG16 encoder–decoder with max-pooling indices.

The network follows Badrinarayanan et al. (SegNet, VGG16 topology with BatchNorm) and Kendall
et al. (Bayesian SegNet). The Bayesian variant adds element-wise dropout at the six central
positions of Kendall's Caffe ``bayesian_segnet_inference.prototxt``, keeping its layer names:

=========  ==================================  ====================================
layer      placement (prototxt)                here
=========  ==================================  ====================================
encdrop3   after ``pool3``                     after encoder block 3's max-pool
encdrop4   after ``pool4``                     after encoder block 4's max-pool
encdrop5   after ``pool5``                     after encoder block 5's max-pool
decdrop5   after ``conv5_1_D``                 after decoder block 5 (before unpool 4)
decdrop4   after ``conv4_1_D``                 after decoder block 4 (before unpool 3)
decdrop3   after ``conv3_1_D``                 after decoder block 3 (before unpool 2)
=========  ==================================  ====================================

So dropout sits *after* decoder blocks 5, 4, 3 (as in the prototxt), not before them. Everything up
to ``encdrop3`` is deterministic: :meth:`SegNet.prefix` computes it once and :meth:`SegNet.suffix`
runs the rest, so Monte Carlo passes can share the prefix. The suffix is itself
:meth:`SegNet.middle` (every dropout layer, at 1/4 to 1/32 of the input resolution) and
:meth:`SegNet.tail` (deterministic, up to full resolution), which a sampler may batch differently.
"""

from __future__ import annotations

import copy
import itertools
from typing import TYPE_CHECKING, Any, NamedTuple, TypeAlias

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = [
    'ARCHITECTURES',
    'DROPOUT_LAYERS',
    'MCDropout',
    'MaskGenerator',
    'ModelError',
    'PooledFeatures',
    'PrefixState',
    'SegNet',
    'bayesian_segnet',
    'build_model',
    'fold_batchnorm',
    'mask_generator',
    'segnet',
]

ENCODER_CHANNELS = ((64, 64), (128, 128), (256, 256, 256), (512, 512, 512), (512, 512, 512))
"""Output channels of the conv3×3+BN+ReLU layers of the five VGG16 encoder blocks (width 1)."""
DECODER_CHANNELS = ((512, 512, 512), (512, 512, 256), (256, 256, 128), (128, 64), (64,))
"""The same for the decoder blocks 5…1 (``conv5_3_D`` … ``conv1_2_D``); then the classifier."""
DROPOUT_LAYERS = ('encdrop3', 'encdrop4', 'encdrop5', 'decdrop5', 'decdrop4', 'decdrop3')
"""Names of the Bayesian SegNet's dropout layers, in the order a forward pass meets them."""
MIN_INPUT_SIZE = 32
"""Smallest input height/width: five 2×2 poolings must leave at least one pixel."""


class ModelError(ValueError):
    """A model configuration or input the networks cannot handle."""


class PooledFeatures(NamedTuple):
    """What max-unpooling needs from an encoder block: indices and the pre-pool size."""

    indices: Tensor
    size: torch.Size


class PrefixState(NamedTuple):
    """Output of the deterministic prefix: pooled block-3 features and the pooling records."""

    features: Tensor
    pools: tuple[PooledFeatures, ...]

    def expand(self, batch: int) -> PrefixState:
        """Return the state of a single image broadcast to ``batch`` identical copies (no copy)."""
        if self.features.shape[0] != 1:
            raise ModelError(f'can only expand a batch of 1, got {self.features.shape[0]}')
        return PrefixState(
            self.features.expand(batch, -1, -1, -1),
            tuple(PooledFeatures(p.indices.expand(batch, -1, -1, -1), p.size) for p in self.pools),
        )


MaskGenerator: TypeAlias = torch.Generator | np.random.Generator
"""A seeded source of Monte Carlo dropout masks (see :func:`mask_generator`)."""


def mask_generator(device: torch.device | str, seed: int) -> MaskGenerator:
    """Return the mask source for tensors on ``device``, seeded with ``seed``.

    On CPUs it is numpy's: torch's CPU generator draws the masks' uniforms one at a time
    (≈ 3 ns each, a tenth of a Monte Carlo pass at width 1/4), numpy fills random bytes in bulk.
    """
    if torch.device(device).type == 'cpu':
        return np.random.default_rng(seed)
    return torch.Generator(device=device).manual_seed(seed)


class MCDropout(nn.Dropout):
    """Element-wise dropout that can also sample at inference time from a given generator.

    With ``generator=None`` it behaves like :class:`torch.nn.Dropout` (active in training mode
    only). With a generator it always drops (Monte Carlo dropout), drawing its Bernoulli masks
    from that generator in the memory order of ``x``, so a seeded generator reproduces the masks;
    the module's mode is unused.
    """

    def forward(self, x: Tensor, generator: MaskGenerator | None = None) -> Tensor:
        """Drop elements of ``x`` with probability ``p`` and rescale the rest by 1/(1-p)."""
        if generator is None:
            return super().forward(x)
        keep = 1.0 - self.p
        if isinstance(generator, np.random.Generator):
            return x.mul(_keep_mask(x, keep, generator)).div_(keep)
        # Bernoulli(keep) masks as uniform < keep, several times faster than bernoulli_ on CPUs.
        mask = torch.empty_like(x).uniform_(generator=generator).lt_(keep)
        return mask.mul_(x).div_(keep)


def _keep_mask(x: Tensor, keep: float, rng: np.random.Generator) -> Tensor:
    """A Bernoulli(keep) 0/1 mask shaped and laid out like ``x``, drawn by numpy.

    uint8, not bool: torch multiplies a float tensor by uint8 faster than by bool.
    """
    layout = torch.empty_like(x, dtype=torch.uint8, device='cpu')  # dense, in x's memory format
    size = layout.numel()
    if keep == 0.5:  # one random bit per element
        flat = np.unpackbits(np.frombuffer(rng.bytes((size + 7) // 8), np.uint8), count=size)
    else:
        flat = (rng.random(size, dtype=np.float32) < keep).view(np.uint8)
    mask = torch.from_numpy(flat).as_strided(layout.shape, layout.stride())
    return mask.to(x.device)


def _conv_bn_relu(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size=3, padding=1, bias=False),
        nn.BatchNorm2d(out_channels),
        nn.ReLU(inplace=True),
    )


def _block(channels: list[int]) -> nn.Sequential:
    """Chain conv3×3+BN+ReLU layers through the channel counts ``channels``."""
    return nn.Sequential(*(_conv_bn_relu(a, b) for a, b in itertools.pairwise(channels)))


def _blocks(in_channels: int, blocks: list[list[int]]) -> nn.ModuleList:
    """Build consecutive blocks, each fed by the previous one's output channels."""
    layers = nn.ModuleList()
    for block in blocks:
        layers.append(_block([in_channels, *block]))
        in_channels = block[-1]
    return layers


def _pool(x: Tensor) -> tuple[Tensor, PooledFeatures]:
    pooled, indices = F.max_pool2d(x, kernel_size=2, stride=2, return_indices=True)
    return pooled, PooledFeatures(indices, x.shape)


def _unpool(x: Tensor, pool: PooledFeatures) -> Tensor:
    return F.max_unpool2d(x, pool.indices, kernel_size=(2, 2), output_size=pool.size[-2:])


def _scaled(channels: int, width: float) -> int:
    return max(1, round(channels * width))


class SegNet(nn.Module):
    """SegNet with the VGG16 topology; ``dropout > 0`` gives the Bayesian SegNet.

    Args:
        num_classes: number of output channels (logits).
        width: channel multiplier (1 = VGG16's 64…512 channels).
        dropout: probability of the six :data:`DROPOUT_LAYERS`; 0 builds none of them.

    ``forward`` takes a normalised float tensor N×3×H×W (H, W ≥ 32, any parity) and returns the
    logits N×num_classes×H×W.

    """

    def __init__(self, num_classes: int = 12, width: float = 1.0, dropout: float = 0.0) -> None:
        super().__init__()
        if num_classes < 1:
            raise ModelError(f'num_classes must be positive, got {num_classes}')
        if not 0 < width <= 4:
            raise ModelError(f'width must be in (0, 4], got {width}')
        if not 0 <= dropout < 1:
            raise ModelError(f'dropout must be in [0, 1), got {dropout}')
        self.num_classes = num_classes
        self.width = width
        self.dropout_rate = dropout
        encoder = [[_scaled(c, width) for c in block] for block in ENCODER_CHANNELS]
        decoder = [[_scaled(c, width) for c in block] for block in DECODER_CHANNELS]
        self.encoder = _blocks(3, encoder)
        self.decoder = _blocks(encoder[-1][-1], decoder)
        self.classifier = nn.Conv2d(decoder[-1][-1], num_classes, kernel_size=3, padding=1)
        self.dropout = nn.ModuleDict(
            {name: MCDropout(dropout) for name in DROPOUT_LAYERS} if dropout > 0 else {}
        )
        _init_weights(self)

    def forward(self, x: Tensor, *, generator: MaskGenerator | None = None) -> Tensor:
        """Return the logits for ``x``; a ``generator`` samples the dropout masks (MC dropout)."""
        return self.suffix(self.prefix(x), generator=generator)

    def prefix(self, x: Tensor) -> PrefixState:
        """Run the deterministic part before ``encdrop3``: encoder blocks 1–3 with their pools."""
        if x.ndim != 4 or x.shape[1] != 3:
            raise ModelError(f'expected an N×3×H×W tensor, got shape {tuple(x.shape)}')
        if min(x.shape[-2:]) < MIN_INPUT_SIZE:
            raise ModelError(
                f'input must be at least {MIN_INPUT_SIZE}×{MIN_INPUT_SIZE} pixels, '
                f'got {tuple(x.shape[-2:])}'
            )
        pools = []
        for block in self.encoder[:3]:
            x, pool = _pool(block(x))
            pools.append(pool)
        return PrefixState(x, tuple(pools))

    def suffix(self, state: PrefixState, *, generator: MaskGenerator | None = None) -> Tensor:
        """Run the rest of the network, from ``encdrop3`` to the logits."""
        return self.tail(self.middle(state, generator=generator), state)

    def middle(self, state: PrefixState, *, generator: MaskGenerator | None = None) -> Tensor:
        """Run the part holding every dropout layer, from ``encdrop3`` to ``decdrop3``."""
        x = self._drop('encdrop3', state.features, generator)
        pool3 = state.pools[2]
        x, pool4 = _pool(self.encoder[3](x))
        x = self._drop('encdrop4', x, generator)
        x, pool5 = _pool(self.encoder[4](x))
        x = self._drop('encdrop5', x, generator)
        x = self._drop('decdrop5', self.decoder[0](_unpool(x, pool5)), generator)
        x = self._drop('decdrop4', self.decoder[1](_unpool(x, pool4)), generator)
        return self._drop('decdrop3', self.decoder[2](_unpool(x, pool3)), generator)

    def tail(self, x: Tensor, state: PrefixState) -> Tensor:
        """Run the deterministic rest after ``decdrop3``: decoder blocks 2 and 1, the classifier.

        ``state`` (for its pooling indices) must have the batch size of ``x``.
        """
        pool1, pool2, _ = state.pools
        x = self.decoder[3](_unpool(x, pool2))
        x = self.decoder[4](_unpool(x, pool1))
        logits: Tensor = self.classifier(x)
        return logits

    def _drop(self, name: str, x: Tensor, generator: MaskGenerator | None) -> Tensor:
        """Apply dropout layer ``name``; the identity in a plain SegNet."""
        if name not in self.dropout:
            return x
        dropped: Tensor = self.dropout[name](x, generator)
        return dropped


def _init_weights(model: nn.Module) -> None:
    for module in model.modules():
        if isinstance(module, nn.Conv2d):
            nn.init.kaiming_normal_(module.weight, mode='fan_out', nonlinearity='relu')
            if module.bias is not None:
                nn.init.zeros_(module.bias)
        elif isinstance(module, nn.BatchNorm2d):
            nn.init.ones_(module.weight)
            nn.init.zeros_(module.bias)


def fold_batchnorm(model: SegNet) -> SegNet:
    """Return an eval-mode copy of ``model`` with each BatchNorm folded into its convolution.

    The copy computes the same function as ``model.eval()`` (up to rounding) with fewer
    operations; it is for inference only (its BatchNorm layers are gone).
    """
    folded = copy.deepcopy(model).eval()
    for layer in folded.modules():
        if (
            isinstance(layer, nn.Sequential)
            and isinstance(layer[0], nn.Conv2d)
            and len(layer) == 3
        ):
            conv, bn = layer[0], layer[1]
            if isinstance(bn, nn.BatchNorm2d):
                layer[0] = fuse_conv_bn_eval(conv, bn)
                layer[1] = nn.Identity()
    return folded


def segnet(*, num_classes: int = 12, width: float = 1.0) -> SegNet:
    """Build a plain SegNet (the bootstrap ensemble members and the deterministic baseline)."""
    return SegNet(num_classes=num_classes, width=width)


def bayesian_segnet(*, num_classes: int = 12, width: float = 1.0, dropout: float = 0.5) -> SegNet:
    """Build a Bayesian SegNet: SegNet with dropout ``dropout`` at the six central layers."""
    if dropout <= 0:
        raise ModelError(f'a Bayesian SegNet needs dropout > 0, got {dropout}')
    return SegNet(num_classes=num_classes, width=width, dropout=dropout)


ARCHITECTURES: dict[str, Callable[..., SegNet]] = {
    'segnet': segnet,
    'bayesian_segnet': bayesian_segnet,
}
"""Builder of each architecture name stored in checkpoints."""


def build_model(arch: str, **kwargs: Any) -> SegNet:
    """Build the architecture named ``arch`` (a key of :data:`ARCHITECTURES`) with ``kwargs``."""
    try:
        builder = ARCHITECTURES[arch]
    except KeyError:
        raise ModelError(
            f'unknown architecture {arch!r}; expected one of {sorted(ARCHITECTURES)}'
        ) from None
    return builder(**kwargs)
