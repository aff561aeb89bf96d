"""Model checkpoints: weights plus the metadata needed to rebuild and use the model.

Format (version 1): a file written by :func:`torch.save` holding a plain dict ::

    {'format': 'riskaware_nav.checkpoint', 'version': 1,
     'meta': '<ModelMeta as a JSON object>', 'state_dict': {name: tensor}}

It contains only strings, ints and tensors, so it is read with ``torch.load(weights_only=True)``:
loading never unpickles arbitrary objects. The JSON keys are the fields of :class:`ModelMeta`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import cv2
import numpy as np
import torch

from riskaware_nav.perception.model import ARCHITECTURES, SegNet, build_model
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS

if TYPE_CHECKING:
    import numpy.typing as npt

__all__ = [
    'DROPOUT_CHECKPOINT',
    'FORMAT',
    'FORMAT_VERSION',
    'IMAGENET_MEAN',
    'IMAGENET_STD',
    'CheckpointError',
    'LoadedModel',
    'ModelMeta',
    'bootstrap_checkpoint',
    'default_weights_dir',
    'load_checkpoint',
    'preprocess',
    'save_checkpoint',
]

FORMAT = 'riskaware_nav.checkpoint'
FORMAT_VERSION = 1
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
DROPOUT_CHECKPOINT = 'bayesian_segnet.pt'
"""File name of the shipped Bayesian SegNet in :func:`default_weights_dir`."""


class CheckpointError(ValueError):
    """A checkpoint file that is missing, unreadable or does not fit its model."""

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        super().__init__(f'checkpoint {os.fspath(path)}: {problem}')
        self.path = Path(path)
        self.problem = problem


@dataclass(frozen=True)
class ModelMeta:
    """Everything a checkpoint says about its model besides the weights.

    Attributes:
        arch: architecture name, a key of :data:`riskaware_nav.perception.model.ARCHITECTURES`.
        width: channel multiplier of the model.
        num_classes: number of output classes (= ``len(class_names)``).
        class_names: name of each output channel.
        class_costs: cost L of each class (Table I of the paper by default).
        input_size: (H, W) the model runs at; images are resized to it.
        mean: per-channel RGB mean subtracted after scaling pixels to [0, 1].
        std: per-channel RGB standard deviation divided by after that.
        dropout: dropout probability of a ``bayesian_segnet`` (None: the builder's default).
        training: JSON-able summary of how the model was trained (data, epochs, seed, …).
        metrics: JSON-able evaluation results (e.g. ``{'test_accuracy': 0.80}``).
        temperature: the logits' temperature T > 0 (temperature scaling: softmax(z / T)),
            fitted on validation frames (``riskaware-nav calibrate``); 1 = uncalibrated.

    """

    arch: str
    width: float
    num_classes: int = len(AEROSCAPES_CLASSES)
    class_names: tuple[str, ...] = AEROSCAPES_CLASSES
    class_costs: tuple[float, ...] = tuple(float(c) for c in DEFAULT_CLASS_COSTS)
    input_size: tuple[int, int] = (360, 480)
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    dropout: float | None = None
    training: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    temperature: float = 1.0

    def __post_init__(self) -> None:
        """Normalise sequences to tuples and check the fields agree with each other."""
        for name in ('class_names', 'class_costs', 'input_size', 'mean', 'std'):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, 'class_costs', tuple(float(c) for c in self.class_costs))
        object.__setattr__(self, 'input_size', tuple(int(s) for s in self.input_size))
        if self.arch not in ARCHITECTURES:
            raise ValueError(
                f'unknown arch {self.arch!r}; expected one of {sorted(ARCHITECTURES)}'
            )
        if not len(self.class_names) == len(self.class_costs) == self.num_classes:
            raise ValueError(
                f'num_classes={self.num_classes} but {len(self.class_names)} class names and '
                f'{len(self.class_costs)} class costs'
            )
        if len(self.input_size) != 2 or min(self.input_size) < 1:
            raise ValueError(f'input_size must be (H, W) > 0, got {self.input_size}')
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise ValueError(f'mean and std need 3 values, std > 0: {self.mean}, {self.std}')
        object.__setattr__(self, 'temperature', float(self.temperature))
        if not 0 < self.temperature < float('inf'):
            raise ValueError(f'temperature must be finite and > 0, got {self.temperature}')

    @property
    def cost_array(self) -> npt.NDArray[np.float32]:
        """The class costs as a float32 array."""
        return np.asarray(self.class_costs, dtype=np.float32)

    def build(self) -> SegNet:
        """Build the (untrained) model this metadata describes."""
        kwargs: dict[str, Any] = {'num_classes': self.num_classes, 'width': self.width}
        if self.dropout is not None:
            kwargs['dropout'] = self.dropout
        return build_model(self.arch, **kwargs)

    def to_json(self) -> str:
        """Serialise to a JSON object (tuples become lists)."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> ModelMeta:
        """Parse what :meth:`to_json` wrote; raise ``ValueError`` on unknown or missing keys."""
        data = json.loads(text)
        if not isinstance(data, dict):
            raise ValueError('metadata is not a JSON object')
        names = {f.name for f in dataclasses.fields(cls)}
        if unknown := sorted(set(data) - names):
            raise ValueError(f'unknown metadata keys {unknown}')
        try:
            return cls(**data)
        except TypeError as exc:
            raise ValueError(f'bad metadata: {exc}') from None


class LoadedModel(NamedTuple):
    """A model rebuilt from a checkpoint (in eval mode) and its metadata."""

    model: SegNet
    meta: ModelMeta


def default_weights_dir() -> Path:
    """Return the folder of the shipped checkpoints, ``riskaware_nav/perception/weights/``."""
    return Path(__file__).resolve().parent / 'weights'


def bootstrap_checkpoint(index: int) -> str:
    """Return the file name of bootstrap ensemble member ``index`` (``bootstrap_0.pt`` …)."""
    return f'bootstrap_{index}.pt'


def shipped_bootstrap_checkpoints() -> list[Path]:
    """Return the shipped bootstrap members ``bootstrap_0.pt``, ``bootstrap_1.pt``, … in order."""
    folder = default_weights_dir()
    paths: list[Path] = []
    while (folder / bootstrap_checkpoint(len(paths))).is_file():
        paths.append(folder / bootstrap_checkpoint(len(paths)))
    return paths


def save_checkpoint(path: str | os.PathLike[str], model: SegNet, meta: ModelMeta) -> None:
    """Write ``model``'s weights and ``meta`` to ``path`` (atomically: via a temporary file)."""
    reference = meta.build()
    expected = (reference.num_classes, reference.width, reference.dropout_rate)
    actual = (model.num_classes, model.width, model.dropout_rate)
    if expected != actual:
        raise CheckpointError(
            path,
            f'model (num_classes, width, dropout)={actual} does not match metadata {expected}',
        )
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    payload = {
        'format': FORMAT,
        'version': FORMAT_VERSION,
        'meta': meta.to_json(),
        'state_dict': state,
    }
    path = Path(path)
    tmp = path.with_name(f'.{path.name}.tmp')
    torch.save(payload, tmp)
    tmp.replace(path)


def load_checkpoint(
    path: str | os.PathLike[str], *, device: str | torch.device = 'cpu'
) -> LoadedModel:
    """Rebuild the model stored at ``path`` on ``device``, in eval mode.

    Raises:
        CheckpointError: the file is missing, truncated or corrupt, not in this format, or its
            weights do not fit the architecture its metadata describes.

    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, 'file not found')
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except pickle.UnpicklingError:
        raise CheckpointError(
            path, 'not a weights-only torch file (corrupt, or holds pickled objects)'
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, IndexError, KeyError) as exc:
        # the weights-only unpickler fails with IndexError/KeyError on some non-torch files
        raise CheckpointError(path, f'unreadable: truncated or corrupt ({exc!r})') from None
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(path, f'not a {FORMAT} file')
    if payload.get('version') != FORMAT_VERSION:
        raise CheckpointError(
            path, f'format version {payload.get("version")!r}, expected {FORMAT_VERSION}'
        )
    try:
        meta = ModelMeta.from_json(payload['meta'])
        model = meta.build()
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(path, f'bad metadata: {exc}') from None
    state = payload.get('state_dict')
    if not isinstance(state, dict):
        raise CheckpointError(path, 'no state_dict')
    _check_state(path, model, state)
    model.load_state_dict(state)
    return LoadedModel(model.to(device).eval(), meta)


def _check_state(path: Path, model: SegNet, state: dict[str, Any]) -> None:
    """Raise a :class:`CheckpointError` listing the keys and shapes that do not fit ``model``."""
    own = model.state_dict()
    problems = []
    if missing := sorted(own.keys() - state.keys()):
        problems.append(f'missing keys {_abbreviate(missing)}')
    if unexpected := sorted(state.keys() - own.keys()):
        problems.append(f'unexpected keys {_abbreviate(unexpected)}')
    shapes = [
        f'{k}: {tuple(state[k].shape)} vs {tuple(v.shape)}'
        for k, v in own.items()
        if k in state and (not isinstance(state[k], torch.Tensor) or state[k].shape != v.shape)
    ]
    if shapes:
        problems.append(f'shape mismatch (checkpoint vs model) {_abbreviate(shapes)}')
    if problems:
        raise CheckpointError(path, 'weights do not fit the metadata: ' + '; '.join(problems))


def _abbreviate(items: list[str], limit: int = 3) -> str:
    shown = ', '.join(items[:limit])
    return shown + (f' and {len(items) - limit} more' if len(items) > limit else '')


def preprocess(image: npt.NDArray[np.uint8], meta: ModelMeta) -> torch.Tensor:
    """Turn an H×W×3 uint8 RGB image into the model's normalised 1×3×h×w float tensor.

    The image is resized (bilinear) to ``meta.input_size`` = (h, w), scaled to [0, 1] and
    normalised with ``meta.mean`` and ``meta.std``. The tensor keeps the image's memory layout,
    which is torch's channels_last.
    """
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f'expected an H×W×3 uint8 RGB image, got {image.dtype} {image.shape}')
    height, width = meta.input_size
    if image.shape[:2] != (height, width):
        image = np.asarray(cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR))
    mean = torch.tensor(meta.mean, dtype=torch.float32) * 255
    scale = 1 / (255 * torch.tensor(meta.std, dtype=torch.float32))
    normalised = torch.from_numpy(np.ascontiguousarray(image)).float().sub_(mean).mul_(scale)
    return normalised.permute(2, 0, 1).unsqueeze(0)
