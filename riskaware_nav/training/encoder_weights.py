"""Start a SegNet's encoder from a torchvision ``vgg16`` or ``vgg16_bn`` state-dict file.

The file is one the user supplies (nothing is downloaded), read with
``torch.load(weights_only=True)``. Its ``features.N.*`` tensors map onto the 13 conv+BN layers of
the encoder in order; ``classifier.*`` is not used.

- ``vgg16`` (convolutions with bias, no BatchNorm): the conv weight is copied and its bias
  becomes the BN shift, with running mean 0, running variance 1 and scale √(1 + eps), so the
  eval-mode layer computes exactly VGG16's ``conv(x) + b``.
- ``vgg16_bn``: conv weight, BN weight, bias, running statistics and batch count are copied; the
  conv bias (torchvision's convolutions keep one before the BN) is folded into the running mean
  (``mean - b``), which gives the same eval-mode function.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import torch
from torch import nn

from riskaware_nav.perception.model import ENCODER_CHANNELS

if TYPE_CHECKING:
    from riskaware_nav.perception.model import SegNet

__all__ = [
    'VGG16_VARIANTS',
    'EncoderWeights',
    'EncoderWeightsError',
    'check_encoder_file',
    'load_encoder_weights',
    'vgg16_feature_shapes',
]

VGG16_VARIANTS = ('vgg16', 'vgg16_bn')
_ZIP_MAGIC = b'PK\x03\x04'
"""How a torch file (torch.save's zip format) begins."""
_PICKLE_PROTO = b'\x80'
"""How a legacy torch file (a pickle, as torchvision's older VGG16 files) begins."""


class EncoderWeightsError(ValueError):
    """An encoder-weights file that cannot start this model's encoder."""

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        super().__init__(f'encoder weights {os.fspath(path)}: {problem}')
        self.path = Path(path)
        self.problem = problem


class EncoderWeights(NamedTuple):
    """Which file started an encoder: name, sha256 and torchvision variant."""

    file: str
    sha256: str
    variant: str


def _feature_indices(batch_norm: bool) -> list[int]:
    """Index in ``features`` of each of VGG16's 13 convolutions (torchvision's ``make_layers``)."""
    indices, position = [], 0
    for block in ENCODER_CHANNELS:
        for _ in block:
            indices.append(position)
            position += 3 if batch_norm else 2  # conv, [BN,] ReLU
        position += 1  # max-pool
    return indices


def vgg16_feature_shapes(variant: str) -> dict[str, tuple[int, ...]]:
    """Key and shape of every ``features.*`` tensor of torchvision's ``variant`` state dict."""
    if variant not in VGG16_VARIANTS:
        raise ValueError(f'unknown VGG16 variant {variant!r}; expected one of {VGG16_VARIANTS}')
    batch_norm = variant == 'vgg16_bn'
    channels = [c for block in ENCODER_CHANNELS for c in block]
    shapes: dict[str, tuple[int, ...]] = {}
    for index, c_in, c_out in zip(
        _feature_indices(batch_norm), [3, *channels[:-1]], channels, strict=True
    ):
        shapes[f'features.{index}.weight'] = (c_out, c_in, 3, 3)
        shapes[f'features.{index}.bias'] = (c_out,)
        if batch_norm:
            for name in ('weight', 'bias', 'running_mean', 'running_var'):
                shapes[f'features.{index + 1}.{name}'] = (c_out,)
            shapes[f'features.{index + 1}.num_batches_tracked'] = ()
    return shapes


def check_encoder_file(path: str | os.PathLike[str]) -> None:
    """Raise :class:`EncoderWeightsError` unless ``path`` is a file that begins as a torch file.

    A cheap check (the first bytes) before any work; :func:`load_encoder_weights` reads the rest.
    """
    path = Path(path)
    if not path.is_file():
        raise EncoderWeightsError(path, 'file not found')
    with path.open('rb') as stream:
        head = stream.read(len(_ZIP_MAGIC))
    if not (head.startswith(_ZIP_MAGIC) or head.startswith(_PICKLE_PROTO)):
        # torch.load's legacy reader raises KeyError, IndexError, ... on arbitrary bytes
        raise EncoderWeightsError(path, 'not a torch file (neither a zip archive nor a pickle)')


def _read(path: Path) -> dict[str, torch.Tensor]:
    """The file's state dict; raise :class:`EncoderWeightsError` for anything else."""
    check_encoder_file(path)
    try:
        state = torch.load(path, map_location='cpu', weights_only=True)
    except pickle.UnpicklingError:
        raise EncoderWeightsError(
            path,
            'not a weights-only torch file (corrupt, or holds pickled objects, e.g. a model)',
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, LookupError) as exc:
        raise EncoderWeightsError(path, f'unreadable: truncated or corrupt ({exc!r})') from None
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise EncoderWeightsError(path, 'not a state dict of tensors')
    return state


def _check(path: Path, state: dict[str, torch.Tensor], variant: str) -> None:
    """Raise naming the first ``features.*`` key whose presence or shape differs from VGG16's."""
    expected = vgg16_feature_shapes(variant)
    for key, shape in expected.items():
        if key not in state:
            raise EncoderWeightsError(
                path, f'not a torchvision {variant} state dict: no {key} (expected {shape})'
            )
        if tuple(state[key].shape) != shape:
            raise EncoderWeightsError(
                path,
                f'not a torchvision {variant} state dict: {key} has shape '
                f'{tuple(state[key].shape)}, expected {shape}',
            )
    for key, value in state.items():
        if key not in expected and not key.startswith('classifier.'):
            raise EncoderWeightsError(
                path,
                f'not a torchvision {variant} state dict: unexpected {key} {tuple(value.shape)}',
            )


def _encoder_keys() -> list[str]:
    """State-dict prefix of each encoder conv+BN layer, in forward order (``encoder.B.L.``)."""
    return [
        f'encoder.{b}.{i}.' for b, block in enumerate(ENCODER_CHANNELS) for i in range(len(block))
    ]


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open('rb') as stream:
        while chunk := stream.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def load_encoder_weights(model: SegNet, path: str | os.PathLike[str]) -> EncoderWeights:
    """Copy a torchvision ``vgg16``/``vgg16_bn`` file's features into ``model``'s encoder.

    Raises:
        EncoderWeightsError: ``model`` is not at width 1, or the file is missing, not a
            weights-only state dict, or not VGG16's (naming the first mismatching key and shape).

    """
    path = Path(path)
    if model.width != 1:
        raise EncoderWeightsError(
            path, f"VGG16 weights need --width 1 (VGG16's channels), got width {model.width:g}"
        )
    state = _read(path)
    variant = 'vgg16_bn' if 'features.1.running_mean' in state else 'vgg16'
    _check(path, state, variant)
    batch_norm = variant == 'vgg16_bn'
    eps = {name: m.eps for name, m in model.named_modules() if isinstance(m, nn.BatchNorm2d)}
    mapped: dict[str, torch.Tensor] = {}
    for index, layer in zip(_feature_indices(batch_norm), _encoder_keys(), strict=True):
        conv, bn = f'features.{index}.', f'features.{index + 1}.'
        bias = state[conv + 'bias'].float()
        mapped[layer + '0.weight'] = state[conv + 'weight']
        if batch_norm:
            for name in ('weight', 'bias', 'running_var', 'num_batches_tracked'):
                mapped[layer + '1.' + name] = state[bn + name]
            mapped[layer + '1.running_mean'] = state[bn + 'running_mean'].float() - bias
        else:
            channels = bias.shape[0]
            mapped[layer + '1.weight'] = torch.full((channels,), (1 + eps[layer + '1']) ** 0.5)
            mapped[layer + '1.bias'] = bias
            mapped[layer + '1.running_mean'] = torch.zeros(channels)
            mapped[layer + '1.running_var'] = torch.ones(channels)
    model.load_state_dict(mapped, strict=False)
    return EncoderWeights(path.name, _sha256(path), variant)
