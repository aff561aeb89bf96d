"""Aeroscapes semantic classes, their traversal costs and colours (the paper's Table I)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    'AEROSCAPES_CLASSES',
    'DEFAULT_CLASS_COSTS',
    'IGNORE_LABEL',
    'KENTLAND_CLASSES',
    'NUM_CLASSES',
    'PALETTE',
    'colorize',
]

AEROSCAPES_CLASSES: tuple[str, ...] = (
    'Background',
    'Person',
    'Bike',
    'Car',
    'Drone',
    'Boat',
    'Animal',
    'Obstacle',
    'Construction',
    'Vegetation',
    'Road',
    'Sky',
)
"""The 12 class names in Aeroscapes label-index order (softmax channel ``c`` is class ``c``)."""

NUM_CLASSES = len(AEROSCAPES_CLASSES)

DEFAULT_CLASS_COSTS: npt.NDArray[np.float32] = np.array(
    [20, 140, 130, 90, 7, 80, 120, 100, 110, 5, 1, 150], dtype=np.float32
)
"""Fixed cost of each class, indexed like :data:`AEROSCAPES_CLASSES` (Table I of the paper)."""
DEFAULT_CLASS_COSTS.flags.writeable = False

PALETTE: npt.NDArray[np.uint8] = np.array(
    [
        [0, 0, 0],
        [128, 0, 0],
        [0, 128, 0],
        [128, 128, 0],
        [0, 0, 128],
        [128, 0, 128],
        [0, 128, 128],
        [128, 128, 128],
        [64, 0, 0],
        [192, 0, 0],
        [64, 128, 0],
        [192, 128, 0],
    ],
    dtype=np.uint8,
)
"""RGB colour of each class: the PASCAL VOC colour map, as used by the Aeroscapes label images."""
PALETTE.flags.writeable = False

IGNORE_LABEL = 255
"""Label value of pixels without ground truth (excluded from losses and accuracies)."""

KENTLAND_CLASSES: tuple[int, ...] = tuple(
    AEROSCAPES_CLASSES.index(name) for name in ('Road', 'Vegetation', 'Construction', 'Car')
)
"""Indices of the four classes labelled in the Kentland Farms data set."""


def colorize(labels: npt.NDArray[np.integer]) -> npt.NDArray[np.uint8]:
    """Return the H×W×3 RGB image of a label map; :data:`IGNORE_LABEL` pixels are white."""
    if labels.ndim != 2:
        raise ValueError(f'labels must be a 2-D array, got shape {labels.shape}')
    unknown = ((labels < 0) | (labels >= NUM_CLASSES)) & (labels != IGNORE_LABEL)
    if unknown.any():
        raise ValueError(f'labels contain values outside 0..{NUM_CLASSES - 1} and {IGNORE_LABEL}')
    rgb = np.full((*labels.shape, 3), 255, dtype=np.uint8)
    known = labels != IGNORE_LABEL
    rgb[known] = PALETTE[labels[known]]
    return rgb
