"""Aeroscapes-layout data sets: split files, image/label pairs, and a torch ``Dataset``.

The layout (of the real Aeroscapes release and of ``riskaware-nav synth``)::

    ROOT/JPEGImages/<id>.jpg          RGB frame
    ROOT/SegmentationClass/<id>.png   single-channel label: class index 0-11, 255 = unlabelled
    ROOT/ImageSets/trn.txt, val.txt   ids, one a line, no extension

Images are resized bilinearly and labels with nearest neighbour to the model input size.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from riskaware_nav.perception.checkpoint import preprocess
from riskaware_nav.semantics.classes import IGNORE_LABEL, NUM_CLASSES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from riskaware_nav.perception.checkpoint import ModelMeta

__all__ = [
    'PAPER_SPLIT',
    'SPLITS',
    'AeroscapesDataset',
    'DatasetError',
    'Sample',
    'Split',
    'check_layout',
    'dataset_split',
    'load_sample',
    'read_ids',
]

SPLITS = ('dataset', 'paper')
PAPER_SPLIT = (1963, 653, 653)
"""The paper's train/validation/test sizes out of Aeroscapes' 3269 images."""


class DatasetError(ValueError):
    """A data set folder, split file, image or label that is missing or malformed."""


class Sample(NamedTuple):
    """An RGB image (H×W×3 uint8) and its label (H×W uint8, ``IGNORE_LABEL`` = unlabelled)."""

    image: NDArray[np.uint8]
    label: NDArray[np.uint8]


class Split(NamedTuple):
    """Ids of the training, validation and test images."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]


def check_layout(root: Path) -> None:
    """Raise ``DatasetError`` unless ``root`` has the three Aeroscapes folders."""
    for folder in ('JPEGImages', 'SegmentationClass', 'ImageSets'):
        if not (root / folder).is_dir():
            raise DatasetError(f'{root}: no {folder}/ folder (not an Aeroscapes-layout data set)')


def read_ids(root: Path, name: str) -> tuple[str, ...]:
    """The ids listed in ``ImageSets/<name>.txt``."""
    path = root / 'ImageSets' / f'{name}.txt'
    if not path.is_file():
        raise DatasetError(f'{root}: no split file ImageSets/{name}.txt')
    ids = tuple(line.strip() for line in path.read_text().splitlines() if line.strip())
    if not ids:
        raise DatasetError(f'{path}: lists no ids')
    return ids


def dataset_split(root: Path, split: str = 'dataset', seed: int = 0) -> Split:
    """The data set's own ``trn``/``val`` split, or the paper's 1963/653/653 split.

    ``paper`` pools the ids of ``trn.txt`` and ``val.txt``, shuffles them with ``seed`` and
    cuts them in the paper's proportions (exactly 1963/653/653 for the 3269 Aeroscapes images).
    """
    check_layout(root)
    train, val = read_ids(root, 'trn'), read_ids(root, 'val')
    if split == 'dataset':
        return Split(train, val, ())
    if split != 'paper':
        raise DatasetError(f'unknown split {split!r}; expected one of {", ".join(SPLITS)}')
    pool = sorted(set(train) | set(val))
    order = np.random.default_rng(seed).permutation(len(pool))
    shuffled = [pool[i] for i in order]
    n_val = round(len(pool) * PAPER_SPLIT[1] / sum(PAPER_SPLIT))
    n_train = len(pool) - 2 * n_val
    return Split(
        tuple(shuffled[:n_train]),
        tuple(shuffled[n_train : n_train + n_val]),
        tuple(shuffled[n_train + n_val :]),
    )


def _load_label(root: Path, sample_id: str) -> NDArray[np.uint8]:
    """Read and check the label of ``sample_id`` (H×W uint8 class indices or 255)."""
    label_path = root / 'SegmentationClass' / f'{sample_id}.png'
    if not label_path.is_file():
        raise DatasetError(
            f'{root}: id {sample_id!r} has no label SegmentationClass/{sample_id}.png'
        )
    label = cv2.imread(str(label_path), cv2.IMREAD_UNCHANGED)
    if label is None or label.ndim != 2 or label.dtype != np.uint8:
        what = 'unreadable' if label is None else f'{label.dtype} of shape {label.shape}'
        raise DatasetError(
            f'{label_path}: expected a single-channel 8-bit label image, got {what}'
        )
    bad = (label >= NUM_CLASSES) & (label != IGNORE_LABEL)
    if bad.any():
        raise DatasetError(
            f'{label_path}: label value {int(label[bad].max())} is not a class index '
            f'(0-{NUM_CLASSES - 1}) or {IGNORE_LABEL}'
        )
    return np.asarray(label, np.uint8)


def _resize_label(label: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.uint8]:
    """``label`` at ``size`` (H, W), nearest neighbour."""
    if label.shape == tuple(size):
        return label
    h, w = size
    return np.asarray(cv2.resize(label, (w, h), interpolation=cv2.INTER_NEAREST), np.uint8)


def load_sample(root: Path, sample_id: str, size: tuple[int, int] | None = None) -> Sample:
    """Read one image and its label, checked, and resized to ``size`` (H, W) if given."""
    label = _load_label(root, sample_id)
    bgr = cv2.imread(str(root / 'JPEGImages' / f'{sample_id}.jpg'), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(
            f'{root}: id {sample_id!r}: missing or unreadable JPEGImages/{sample_id}.jpg'
        )
    if bgr.shape[:2] != label.shape:
        raise DatasetError(
            f'{root}: id {sample_id!r}: image is {bgr.shape[0]}x{bgr.shape[1]} but label is '
            f'{label.shape[0]}x{label.shape[1]}'
        )
    image = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    if size is not None and image.shape[:2] != tuple(size):
        h, w = size
        image = cv2.resize(image, (w, h), interpolation=cv2.INTER_LINEAR)
        label = _resize_label(label, size)
    return Sample(np.ascontiguousarray(image), np.ascontiguousarray(label))


def _augment(rng: np.random.Generator, sample: Sample, crop: tuple[int, int]) -> Sample:
    """Random zoom, crop, horizontal flip and light colour jitter."""
    image, label = sample
    h, w = label.shape
    zoom = rng.uniform(1.0, 1.4)
    if zoom > 1.05:
        size = (round(w * zoom), round(h * zoom))
        image = np.asarray(cv2.resize(image, size, interpolation=cv2.INTER_LINEAR), np.uint8)
        label = np.asarray(cv2.resize(label, size, interpolation=cv2.INTER_NEAREST), np.uint8)
    ch, cw = crop
    y = int(rng.integers(0, label.shape[0] - ch + 1))
    x = int(rng.integers(0, label.shape[1] - cw + 1))
    image, label = image[y : y + ch, x : x + cw], label[y : y + ch, x : x + cw]
    if rng.random() < 0.5:
        image, label = image[:, ::-1], label[:, ::-1]
    pixels = image.astype(np.float32)
    grey = pixels.mean(axis=2, keepdims=True)
    pixels = grey + (pixels - grey) * rng.uniform(0.85, 1.15)
    pixels = (pixels - 128) * rng.uniform(0.85, 1.15) + 128 + rng.uniform(-15, 15)
    pixels *= rng.uniform(0.95, 1.05, 3).astype(np.float32)
    image = np.clip(pixels, 0, 255).astype(np.uint8)
    return Sample(np.ascontiguousarray(image), np.ascontiguousarray(label))


class AeroscapesDataset(Dataset[tuple[torch.Tensor, torch.Tensor]]):
    """Image/label pairs resized to the model input, as (normalised 3×H×W float, H×W long).

    Every label is read and checked when the data set is built (so a bad file fails at once).
    With ``preload`` the images are too, and all samples are kept in memory at the model input
    size; without it each access decodes its image (in the DataLoader's worker processes). With
    ``crop`` set, each access returns a randomly zoomed, cropped, flipped and colour-jittered
    sample of that size (training augmentation), drawn from a generator seeded by the
    :meth:`reseed` seed and the index, so the samples do not depend on the worker or the order.
    """

    def __init__(
        self,
        root: Path,
        ids: Sequence[str],
        meta: ModelMeta,
        *,
        crop: tuple[int, int] | None = None,
        seed: int = 0,
        preload: bool = True,
    ) -> None:
        check_layout(root)
        if not ids:
            raise DatasetError(f'{root}: no ids to load')
        if crop is not None and (crop[0] > meta.input_size[0] or crop[1] > meta.input_size[1]):
            raise DatasetError(f'crop {crop} is larger than the input size {meta.input_size}')
        self.root = root
        self.meta = meta
        self.ids = tuple(ids)
        unique = dict.fromkeys(self.ids)
        self.samples: list[Sample] | None = None
        if preload:
            loaded = {i: load_sample(root, i, meta.input_size) for i in unique}
            self.samples = [loaded[i] for i in self.ids]
            labels = {i: s.label for i, s in loaded.items()}
        else:
            for i in unique:
                if not (root / 'JPEGImages' / f'{i}.jpg').is_file():
                    raise DatasetError(f'{root}: id {i!r}: missing JPEGImages/{i}.jpg')
            labels = {i: _resize_label(_load_label(root, i), meta.input_size) for i in unique}
        self.pixels = np.stack(
            [np.bincount(labels[i].ravel(), minlength=256)[:NUM_CLASSES] for i in self.ids]
        )
        self.crop = crop
        self.crop_meta = dataclasses.replace(meta, input_size=crop) if crop else meta
        self.seed: tuple[int, ...] = (seed,)

    def reseed(self, *seed: int) -> None:
        """Set the seed of the augmentation (e.g. ``(seed, epoch)``, for resumable runs)."""
        self.seed = seed

    def __len__(self) -> int:
        """Number of samples (repeated ids count each time)."""
        return len(self.ids)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Sample ``index`` as (image tensor, label tensor)."""
        if self.samples is None:
            sample = load_sample(self.root, self.ids[index], self.meta.input_size)
        else:
            sample = self.samples[index]
        if self.crop is not None:
            rng = np.random.default_rng([*self.seed, index])
            sample = _augment(rng, sample, self.crop)
        return preprocess(sample.image, self.crop_meta)[0].contiguous(), torch.from_numpy(
            sample.label.astype(np.int64)
        )

    def class_pixels(self) -> NDArray[np.int64]:
        """Samples × classes pixel counts (unlabelled pixels not counted)."""
        return self.pixels
