"""Temperature scaling (Guo et al. 2017): one scalar T per model, softmax(z / T).

:func:`fit_temperature` finds the T of least negative log-likelihood on validation pixels;
the checkpoint's metadata stores it (``ModelMeta.temperature``) and the :class:`Segmenter`
divides every pass's logits by it (folded into the classifier). T leaves the argmax, and
so the labels and L, unchanged; it changes the probabilities, V̂ and the ECE.
"""

from __future__ import annotations

import math

import torch

__all__ = ['TEMPERATURE_RANGE', 'CalibrationError', 'fit_temperature', 'temperature_nll']

TEMPERATURE_RANGE = (0.05, 20.0)
"""The temperatures :func:`fit_temperature` searches."""
_GOLDEN = (math.sqrt(5) - 1) / 2


class CalibrationError(ValueError):
    """Logits or labels that no temperature can be fitted to."""


def temperature_nll(logits: torch.Tensor, labels: torch.Tensor, temperature: float) -> float:
    """Mean negative log-likelihood (nats) of ``labels`` under softmax(logits / T).

    logits: N×C; labels: N class indices.
    """
    scaled = logits.double() / temperature
    picked = scaled.gather(1, labels.long()[:, None])[:, 0]
    return float((torch.logsumexp(scaled, dim=1) - picked).mean())


def fit_temperature(logits: torch.Tensor, labels: torch.Tensor, *, tol: float = 1e-4) -> float:
    """The T in :data:`TEMPERATURE_RANGE` of least :func:`temperature_nll` (to ``tol`` in log T).

    The NLL is convex in 1/T, so golden-section search in log T finds its minimum.

    Raises:
        CalibrationError: shapes that do not fit, no pixels, labels out of range or non-finite
            logits.

    """
    if logits.ndim != 2 or labels.shape != logits.shape[:1]:
        msg = f'need N×C logits and N labels, got {tuple(logits.shape)}, {tuple(labels.shape)}'
        raise CalibrationError(msg)
    if len(labels) == 0:
        raise CalibrationError('no labelled pixels to fit a temperature to')
    if not torch.isfinite(logits).all():
        raise CalibrationError('logits contain NaN or infinite values')
    if labels.min() < 0 or labels.max() >= logits.shape[1]:
        msg = f'labels must be class indices 0..{logits.shape[1] - 1}'
        raise CalibrationError(msg)
    low, high = (math.log(t) for t in TEMPERATURE_RANGE)
    a, b = high - _GOLDEN * (high - low), low + _GOLDEN * (high - low)
    nll_a, nll_b = (temperature_nll(logits, labels, math.exp(x)) for x in (a, b))
    while high - low > tol:
        if nll_a <= nll_b:
            high, b, nll_b = b, a, nll_a
            a = high - _GOLDEN * (high - low)
            nll_a = temperature_nll(logits, labels, math.exp(a))
        else:
            low, a, nll_a = a, b, nll_b
            b = low + _GOLDEN * (high - low)
            nll_b = temperature_nll(logits, labels, math.exp(b))
    return math.exp((low + high) / 2)
