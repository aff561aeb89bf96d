"""Temperature scaling of checkpoints on a data set's validation frames.

:func:`calibrate_checkpoint` fits one temperature per model
(:func:`riskaware_nav.perception.calibration.fit_temperature`) on the logits of a sample of
labelled validation pixels (dropout off: the deterministic pass) and writes it, with the
validation NLL and ECE before and after, into the checkpoint's metadata (``temperature`` and
``metrics['calibration']``). :func:`method_calibration` measures the reliability of a
segmenter's methods (the mean softmax of T passes or K members) on validation frames.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from riskaware_nav.evaluation.metrics import Calibration
from riskaware_nav.perception.calibration import fit_temperature, temperature_nll
from riskaware_nav.perception.checkpoint import load_checkpoint, preprocess, save_checkpoint
from riskaware_nav.semantics.classes import IGNORE_LABEL
from riskaware_nav.training.dataset import load_sample

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from riskaware_nav.perception.checkpoint import LoadedModel
    from riskaware_nav.perception.sampler import Segmenter

__all__ = [
    'ECE_BINS',
    'CalibrationResult',
    'calibrate_checkpoint',
    'method_calibration',
    'validation_logits',
]

ECE_BINS = 15
"""Bins of the ECE (as in the evaluation's report)."""


class CalibrationResult(NamedTuple):
    """A fitted temperature and the validation figures before (T = 1) and after it."""

    temperature: float
    pixels: int
    nll_before: float
    nll_after: float
    ece_before: float
    ece_after: float


def validation_logits(
    loaded: LoadedModel,
    root: Path,
    ids: Sequence[str],
    *,
    pixels_per_image: int = 2000,
    seed: int = 0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Logits (N×C, dropout off) and labels (N) of labelled validation pixels.

    Up to ``pixels_per_image`` labelled pixels of each frame, drawn with ``seed``, at the
    model's input size.
    """
    model, meta = loaded
    rng = np.random.default_rng(seed)
    logits, labels = [], []
    with torch.inference_mode():
        for sample_id in ids:
            sample = load_sample(root, sample_id, meta.input_size)
            flat = np.flatnonzero(sample.label != IGNORE_LABEL)
            if flat.size > pixels_per_image:
                flat = np.sort(rng.choice(flat, pixels_per_image, replace=False))
            z = model.eval()(preprocess(sample.image, meta)).float()[0]
            index = torch.from_numpy(flat)
            logits.append(z.reshape(z.shape[0], -1)[:, index].T)
            labels.append(torch.from_numpy(sample.label.ravel()[flat].astype(np.int64)))
    return torch.cat(logits), torch.cat(labels)


def _ece(logits: torch.Tensor, labels: torch.Tensor, temperature: float) -> float:
    probs = (logits / temperature).softmax(dim=1)
    confidence, predicted = probs.max(dim=1)
    calibration = Calibration(ECE_BINS)
    calibration.add(confidence.numpy(), (predicted == labels).numpy())
    return calibration.ece


def calibrate_checkpoint(
    path: Path,
    root: Path,
    ids: Sequence[str],
    *,
    pixels_per_image: int = 2000,
    seed: int = 0,
    write: bool = True,
) -> CalibrationResult:
    """Fit the temperature of the checkpoint at ``path`` on frames ``ids`` of ``root``.

    ``write``: store it (and the figures) in the checkpoint's metadata, atomically.
    """
    loaded = load_checkpoint(path)
    logits, labels = validation_logits(
        loaded, root, ids, pixels_per_image=pixels_per_image, seed=seed
    )
    temperature = fit_temperature(logits, labels)
    result = CalibrationResult(
        temperature,
        len(labels),
        temperature_nll(logits, labels, 1.0),
        temperature_nll(logits, labels, temperature),
        _ece(logits, labels, 1.0),
        _ece(logits, labels, temperature),
    )
    if write:
        figures = {k: round(v, 5) for k, v in result._asdict().items() if k != 'pixels'}
        metrics = {
            **loaded.meta.metrics,
            'calibration': {**figures, 'pixels': result.pixels, 'frames': len(ids)},
        }
        meta = dataclasses.replace(loaded.meta, temperature=temperature, metrics=metrics)
        save_checkpoint(path, loaded.model, meta)
    return result


def method_calibration(
    segmenter: Segmenter,
    root: Path,
    ids: Sequence[str],
    methods: Sequence[tuple[str, int, int]],
) -> dict[str, Calibration]:
    """The reliability of each (method, T, K) of ``segmenter`` on frames ``ids`` of ``root``.

    Over every labelled pixel, at the models' input size; named e.g. ``dropout T=5``.
    """
    curves: dict[str, Calibration] = {}
    for method, num_samples, num_bootstraps in methods:
        calibration = Calibration(ECE_BINS)
        for sample_id in ids:
            sample = load_sample(root, sample_id, segmenter.meta.input_size)
            seg = segmenter.segment(
                sample.image,
                method=method,
                num_samples=num_samples,
                num_bootstraps=num_bootstraps,
            )
            labelled = sample.label != IGNORE_LABEL
            correct = seg.labels[labelled] == sample.label[labelled]
            calibration.add(np.clip(seg.confidence[labelled], 0, 1), correct)
        name = {'dropout': f' T={num_samples}', 'bootstrap': f' K={num_bootstraps}'}
        curves[method + name.get(method, '')] = calibration
    return curves
