"""A mild domain shift: the same scenes and labels through another sensor and other light.

:func:`sensor_shift` changes only what a camera and the weather change — exposure (gamma), white
balance (per-channel gain), contrast, optical blur and sensor noise — never the scene content, so
a bag shifted by :func:`shift_bag` has the labels of its source frame by frame. It sits beside
the strong shift of ``synth --domain shifted`` (other scenes, classes, altitude).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from riskaware_nav.io.bags import LabelledImage, read_frames, write_bag

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

__all__ = ['sensor_shift', 'shift_bag']


def sensor_shift(image: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
    """Return ``image`` (H×W×3 uint8 RGB) as another camera would see it in other light.

    Drawn per image: gamma in [0.6, 0.8] or [1.25, 1.6], channel gains in [0.8, 1.2], contrast
    in [0.7, 0.9], a Gaussian blur of σ in [0.6, 1.2] px and Gaussian noise of σ in [4, 10]
    grey levels.
    """
    x = image.astype(np.float32) / 255.0
    gamma = rng.uniform(0.6, 0.8) if rng.random() < 0.5 else rng.uniform(1.25, 1.6)
    x = x**gamma
    x = x * rng.uniform(0.8, 1.2, size=3).astype(np.float32)
    mean = x.mean(axis=(0, 1), keepdims=True)
    x = mean + rng.uniform(0.7, 0.9) * (x - mean)
    x = cv2.GaussianBlur(x, (0, 0), sigmaX=float(rng.uniform(0.6, 1.2)))
    x = x + rng.normal(0.0, rng.uniform(4.0, 10.0) / 255.0, size=x.shape).astype(np.float32)
    return np.asarray(np.clip(np.rint(x * 255.0), 0, 255), dtype=np.uint8)


def shift_bag(source: Path, target: Path, *, seed: int = 0, storage: str = 'mcap') -> int:
    """Write ``source``'s usable frames, their images shifted, to a new bag; return the count.

    The stamps keep the source's frame rate from the first usable frame; the labels are copied.
    """
    rng = np.random.default_rng(seed)
    frames = [
        LabelledImage(sensor_shift(f.image, rng), f.labels)
        for f in read_frames(source)
        if f.image is not None and f.labels is not None and f.skip_reason is None
    ]
    return write_bag(target, frames, storage=storage)
