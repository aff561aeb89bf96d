"""Synthetic aerial scenes in the Aeroscapes layout: the embedded default dataset, in two domains.

``aeroscapes`` imitates the training set: nadir and oblique drone frames of towns, suburbs, parks,
farmland and waterfronts with all 12 classes, dominated by background, vegetation and road.
``shifted`` plays the role of the paper's Kentland test set: low-flying farm imagery under other
light, with another palette, coarser textures, blur, noise and lookalike objects (gravel tracks
instead of marked asphalt, crop rows, corrugated metal barns and silos, pick-ups).
Like Kentland it is labelled with road, vegetation, construction and car only; every other pixel
is ``IGNORE_LABEL`` (255).

A scene depends only on ``(seed, domain, index)``, so a dataset is deterministic for a seed and
its first images do not change with ``count``.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, IGNORE_LABEL, KENTLAND_CLASSES
from riskaware_nav.synthesis.canvas import SKY, Canvas, Floats, Style, noise
from riskaware_nav.synthesis.recipes import SCENE_KINDS, compose

__all__ = [
    'DOMAINS',
    'Scene',
    'SynthError',
    'SynthSummary',
    'domain_style',
    'render_scene',
    'sensor_effects',
    'write_dataset',
]

DOMAINS = ('aeroscapes', 'shifted')


class SynthError(ValueError):
    """Bad generator arguments."""


class Scene(NamedTuple):
    """One synthetic frame: RGB image and its class-index label (``IGNORE_LABEL`` unlabelled)."""

    image: NDArray[np.uint8]
    label: NDArray[np.uint8]


class SynthSummary(NamedTuple):
    """What ``write_dataset`` wrote: split sizes and the pixel frequency of each class."""

    root: Path
    train_ids: tuple[str, ...]
    val_ids: tuple[str, ...]
    class_frequency: tuple[float, ...]


_STYLES: dict[str, Style] = {
    'aeroscapes': Style(
        altitude=(0.7, 1.35),
        oblique=0.45,
        sky=0.45,
        scenes=(0.3, 0.25, 0.15, 0.15, 0.15),
        ground=((0.55, 0.52, 0.48), (0.62, 0.6, 0.57), (0.5, 0.44, 0.36), (0.7, 0.66, 0.58)),
        grass=((0.27, 0.42, 0.18), (0.33, 0.47, 0.22), (0.22, 0.36, 0.16), (0.38, 0.5, 0.25)),
        asphalt=((0.3, 0.3, 0.31), (0.36, 0.36, 0.37), (0.25, 0.25, 0.27)),
        roofs=((0.62, 0.3, 0.22), (0.45, 0.45, 0.47), (0.3, 0.3, 0.33), (0.55, 0.4, 0.3)),
        cars=(
            (0.9, 0.9, 0.9),
            (0.1, 0.1, 0.11),
            (0.6, 0.62, 0.64),
            (0.65, 0.1, 0.1),
            (0.1, 0.2, 0.5),
        ),
        water=((0.12, 0.25, 0.35), (0.15, 0.3, 0.3), (0.1, 0.2, 0.28)),
        marked_roads=0.8,
        crop_rows=0.0,
        metal_roofs=0.0,
        texture=1.0,
        sun=(0.3, 0.8),
        shadow=(0.35, 0.55),
        cast=((0.95, 0.95, 0.95), (1.05, 1.05, 1.05)),
        gamma=(0.9, 1.1),
        saturation=(0.85, 1.15),
        blur=(0.0, 0.6),
        noise=(0.005, 0.015),
        jpeg=(88, 95),
        labelled=None,
    ),
    'shifted': Style(
        altitude=(1.2, 1.9),
        oblique=0.15,
        sky=0.3,
        scenes=(0.0, 0.25, 0.1, 0.55, 0.1),
        ground=((0.6, 0.5, 0.36), (0.52, 0.44, 0.33), (0.66, 0.58, 0.45)),
        grass=((0.36, 0.45, 0.2), (0.42, 0.48, 0.24), (0.3, 0.42, 0.2), (0.4, 0.42, 0.22)),
        asphalt=((0.5, 0.47, 0.42), (0.45, 0.43, 0.4), (0.56, 0.52, 0.46)),
        roofs=((0.66, 0.68, 0.7), (0.55, 0.2, 0.18), (0.4, 0.47, 0.52), (0.72, 0.7, 0.64)),
        cars=((0.85, 0.85, 0.8), (0.55, 0.12, 0.1), (0.15, 0.35, 0.15), (0.75, 0.55, 0.1)),
        water=((0.25, 0.3, 0.22), (0.3, 0.32, 0.25)),
        marked_roads=0.1,
        crop_rows=0.5,
        metal_roofs=0.7,
        texture=1.5,
        sun=(0.7, 1.5),
        shadow=(0.2, 0.6),
        cast=((0.98, 0.9, 0.8), (1.1, 1.0, 0.92)),
        gamma=(0.75, 1.3),
        saturation=(0.6, 1.3),
        blur=(0.6, 1.4),
        noise=(0.015, 0.035),
        jpeg=(60, 80),
        labelled=KENTLAND_CLASSES,
    ),
}


def _sky(rng: np.random.Generator, shape: tuple[int, int]) -> tuple[Floats, Floats]:
    """A sky gradient with clouds, and the horizon haze colour."""
    h, w = shape
    top = np.array([0.35, 0.55, 0.85], np.float32) * rng.uniform(0.85, 1.1)
    horizon = np.array([0.78, 0.84, 0.9], np.float32) * rng.uniform(0.9, 1.05)
    t = np.linspace(0, 1, h, dtype=np.float32)[:, None, None]
    sky = np.broadcast_to(top * (1 - t) + horizon * t, (h, w, 3)).copy()
    clouds = np.clip(noise(rng, (h, w), rng.uniform(40, 120), 3) * 2 - rng.uniform(0, 1), 0, 1)
    sky = sky * (1 - 0.8 * clouds[..., None]) + 0.95 * 0.8 * clouds[..., None]
    return sky, horizon


def _oblique(
    rng: np.random.Generator, canvas: Canvas, size: tuple[int, int], with_sky: bool
) -> tuple[Floats, NDArray[np.uint8]]:
    """Tilt the ground plane into a perspective view, with a sky strip above the horizon."""
    h, w = size
    horizon = int(rng.uniform(0.06, 0.25) * h) if with_sky else -int(rng.uniform(0, 0.2) * h)
    top = 0.5 * w * rng.uniform(1.02, 1.15)
    bottom = top / rng.uniform(0.45, 0.7)
    cx = 0.5 * w + rng.uniform(-0.05, 0.05) * w
    src = np.array([[0, 0], [canvas.w, 0], [canvas.w, canvas.h], [0, canvas.h]], np.float32)
    dst = np.array(
        [[cx - top, horizon], [cx + top, horizon], [cx + bottom, h], [cx - bottom, h]], np.float32
    )
    warp = cv2.getPerspectiveTransform(src, dst)
    image = cv2.warpPerspective(
        canvas.image, warp, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
    )
    label = cv2.warpPerspective(
        canvas.label, warp, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT
    )
    if with_sky:
        sky, haze = _sky(rng, (horizon + 1, w))
        image[: horizon + 1] = sky
        label[: horizon + 1] = SKY
        depth = np.clip(1 - (np.arange(h, dtype=np.float32) - horizon) / (0.5 * h), 0, 1) ** 2
        image = image * (1 - 0.6 * depth[:, None, None]) + haze * 0.6 * depth[:, None, None]
    return image.astype(np.float32), label.astype(np.uint8)


def sensor_effects(
    rng: np.random.Generator, style: Style, image: Floats, scale: float
) -> NDArray[np.uint8]:
    """Light colour, gamma, saturation, vignetting, blur and noise; to 8-bit."""
    h, w = image.shape[:2]
    cast = rng.uniform(style.cast[0], style.cast[1]).astype(np.float32)
    image = np.clip(image * cast * rng.uniform(0.9, 1.1), 0, 1) ** rng.uniform(*style.gamma)
    grey = image.mean(axis=2, keepdims=True)
    image = grey + (image - grey) * rng.uniform(*style.saturation)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
    image *= (1 - rng.uniform(0.0, 0.15) * r2 / 2)[..., None]
    grain = rng.uniform(0.02, 0.05) * noise(rng, (h, w), 2.5, 2)
    image *= (1 + grain)[..., None]
    sigma = rng.uniform(*style.blur) * scale
    if sigma > 0.3:
        image = np.asarray(cv2.GaussianBlur(image, (0, 0), sigma), np.float32)
    image = image + rng.normal(0, rng.uniform(*style.noise), image.shape).astype(np.float32)
    out: NDArray[np.uint8] = np.clip(image * 255 + 0.5, 0, 255).astype(np.uint8)
    return out


def domain_style(domain: str) -> Style:
    """The look of a domain; SynthError for an unknown one."""
    try:
        return _STYLES[domain]
    except KeyError:
        raise SynthError(
            f'unknown domain {domain!r}; expected one of {", ".join(DOMAINS)}'
        ) from None


def render_scene(
    seed: int, index: int, domain: str = 'aeroscapes', size: tuple[int, int] = (360, 480)
) -> Scene:
    """Render scene ``index`` of the dataset ``(seed, domain)`` at ``size`` (H, W)."""
    style = domain_style(domain)
    h, w = size
    if h < 32 or w < 32:
        raise SynthError(f'image size {h}x{w} is too small; need at least 32x32')
    rng = np.random.default_rng([seed, DOMAINS.index(domain), index])
    frame_scale = min(h / 360, w / 480)
    oblique = rng.random() < style.oblique
    scale = frame_scale * rng.uniform(*style.altitude) * (0.55 if oblique else 1.0)
    canvas = Canvas(rng, style, (h, w), scale)
    compose(canvas, str(rng.choice(SCENE_KINDS, p=style.scenes)))
    if oblique:
        image, label = _oblique(rng, canvas, (h, w), bool(rng.random() < style.sky))
    else:
        image, label = canvas.image, canvas.label
    rgb = sensor_effects(rng, style, image, frame_scale)
    if style.labelled is not None:
        keep = np.isin(label, style.labelled)
        label = np.where(keep, label, IGNORE_LABEL).astype(np.uint8)
    return Scene(rgb, label)


def write_dataset(
    out: Path,
    count: int,
    seed: int = 0,
    domain: str = 'aeroscapes',
    size: tuple[int, int] = (360, 480),
    val_fraction: float = 0.2,
    first: int = 0,
) -> SynthSummary:
    """Write scenes ``first`` … ``first + count - 1`` to ``out`` in the Aeroscapes layout.

    The ids are the scene indices (``000042``); the last ``val_fraction`` of them go to ``val``.
    """
    if count < 1 or first < 0:
        raise SynthError(f'count must be at least 1 and first at least 0, got {count}, {first}')
    if not 0.0 <= val_fraction < 1.0:
        raise SynthError(f'val fraction must be in [0, 1), got {val_fraction}')
    images, labels, sets = out / 'JPEGImages', out / 'SegmentationClass', out / 'ImageSets'
    for folder in (images, labels, sets):
        folder.mkdir(parents=True, exist_ok=True)
    style = domain_style(domain)
    histogram = np.zeros(256, np.int64)
    ids = []
    for index in range(first, first + count):
        scene = render_scene(seed, index, domain, size)
        quality = int(np.random.default_rng([seed, index, 99]).integers(*style.jpeg))
        name = f'{index:06d}'
        bgr = cv2.cvtColor(scene.image, cv2.COLOR_RGB2BGR)
        if not cv2.imwrite(str(images / f'{name}.jpg'), bgr, [cv2.IMWRITE_JPEG_QUALITY, quality]):
            raise OSError(f'cannot write {images / name}.jpg')
        if not cv2.imwrite(str(labels / f'{name}.png'), scene.label):
            raise OSError(f'cannot write {labels / name}.png')
        histogram += np.bincount(scene.label.ravel(), minlength=256)
        ids.append(name)
    n_val = round(count * val_fraction)
    train, val = ids[: count - n_val], ids[count - n_val :]
    (sets / 'trn.txt').write_text(''.join(f'{i}\n' for i in train))
    (sets / 'val.txt').write_text(''.join(f'{i}\n' for i in val))
    counts = histogram[: len(AEROSCAPES_CLASSES)]
    frequency = tuple(float(c) for c in counts / max(1, counts.sum()))
    return SynthSummary(out, tuple(train), tuple(val), frequency)
