"""Segment an image and estimate its cost uncertainty by MC dropout and/or a bootstrap ensemble.

:class:`Segmenter` runs the four samplers of the paper's comparison:

- ``deterministic``: the Bayesian SegNet with dropout off (weight averaging), the risk-neutral
  baseline; without a dropout model, bootstrap member 0. One output, so V̂ = 0 for the cost
  measures.
- ``dropout``: T = ``num_samples`` Monte Carlo dropout passes (Algorithm 1). Only the dropout
  layers are stochastic (BatchNorm stays in eval mode); the deterministic prefix before the first
  dropout layer runs once and is shared by all passes, which run in chunks of ``max_batch``.
- ``bootstrap``: the first K = ``num_bootstraps`` ensemble members, one pass each (Algorithm 2).
- ``combined``: both; V̂ is the per-pixel maximum of the two uncertainties (the paper's
  conservative suggestion) and the labels are the argmax of the average of the two mean softmax
  outputs (:func:`riskaware_nav.perception.uncertainty.combine_conservative`).

Statistics accumulate pass by pass on the device (:class:`RunningConfidence`). For inference the
models get their BatchNorm folded into the convolutions and run in channels_last memory layout,
optionally (on CUDA) under float16/bfloat16 autocast.
"""

from __future__ import annotations

import contextlib
import time
from typing import TYPE_CHECKING, Any, NamedTuple

import cv2
import numpy as np
import torch

from riskaware_nav.maps.costmap import cvar_cost, expected_cost
from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    LoadedModel,
    ModelMeta,
    bootstrap_checkpoint,
    default_weights_dir,
    load_checkpoint,
    preprocess,
    shipped_bootstrap_checkpoints,
)
from riskaware_nav.perception.model import SegNet, fold_batchnorm, mask_generator
from riskaware_nav.perception.uncertainty import (
    ConfidenceEstimate,
    RunningConfidence,
    combine_conservative,
)
from riskaware_nav.semantics.names import METHODS, PRECISION_NAMES, RISK_MEASURES

if TYPE_CHECKING:
    import os
    from collections.abc import Callable, Sequence

    import numpy.typing as npt

__all__ = ['METHODS', 'PRECISIONS', 'SamplerError', 'Segmentation', 'Segmenter', 'resolve_device']

PRECISIONS = dict(
    zip(PRECISION_NAMES, (torch.float32, torch.float16, torch.bfloat16), strict=True)
)
"""Names of the ``precision`` option; the two 16-bit ones run the models under autocast."""
DEFAULT_MAX_BATCH = {'cpu': 5, 'cuda': 16}
"""Passes per chunk by device type (see BENCHMARKS.md). On CPUs only the low-resolution dropout
middle of a chunk runs as one batch, the full-resolution tail pass by pass; on GPUs all of it."""


class SamplerError(ValueError):
    """A sampling request or model set the segmenter cannot serve."""


class Segmentation(NamedTuple):
    """Outcome of :meth:`Segmenter.segment`, at the requested output size."""

    labels: npt.NDArray[np.uint8]
    """Predicted class per pixel, H×W."""
    class_cost: npt.NDArray[np.float32]
    """L(p), the cost of the predicted class (E_Ô[cost] for ``expected_cost`` and ``cvar``)."""
    uncertainty: npt.NDArray[np.float32]
    """V̂(p) in the requested measure."""
    method: str
    num_samples: int
    """Stochastic outputs used: T, K, T + K, or 1 for ``deterministic``."""
    inference_ms: float
    """Wall time of the call."""
    confidence: npt.NDArray[np.float32]
    """max over c of Ô(p, c), the top mean softmax probability, H×W (for calibration)."""
    class_probabilities: npt.NDArray[np.float32] | None
    """Ô(p, c), the mean softmax output, H×W×C (resized bilinearly; for fusion), if asked for."""


class Segmenter:
    """Per-pixel labels, class cost and cost uncertainty of images by the paper's samplers.

    Args:
        dropout_model: the Bayesian SegNet (for ``deterministic``, ``dropout``, ``combined``).
        bootstrap_models: the ensemble members (plain SegNets) for ``bootstrap``, ``combined``.
        device: ``'auto'`` (CUDA when available, else CPU) or a torch device.
        max_batch: passes per chunk; default :data:`DEFAULT_MAX_BATCH` for the device type.
            Halved automatically when CUDA runs out of memory.
        seed: seed of the dropout masks; every call with the same seed gives the same result
            (on the same device with the same ``max_batch``).
        precision: a key of :data:`PRECISIONS`; 16-bit autocast is meant for CUDA.
        channels_last: run in channels_last memory layout (faster on CPUs and GPUs).
        calibrated: divide each model's logits by its metadata's ``temperature`` (temperature
            scaling, :mod:`riskaware_nav.perception.calibration`); False: T = 1.

    All models must share the class names and the preprocessing (input size, mean, std).

    """

    def __init__(
        self,
        dropout_model: LoadedModel | None,
        bootstrap_models: Sequence[LoadedModel],
        *,
        device: str | torch.device = 'auto',
        max_batch: int | None = None,
        seed: int = 0,
        precision: str = 'float32',
        channels_last: bool = True,
        calibrated: bool = True,
    ) -> None:
        loaded = ([dropout_model] if dropout_model is not None else []) + list(bootstrap_models)
        if not loaded:
            raise SamplerError('a segmenter needs a dropout model or bootstrap models')
        if dropout_model is not None and not dropout_model.model.dropout:
            raise SamplerError('the dropout model has no dropout layers (a plain SegNet)')
        self.meta: ModelMeta = loaded[0].meta
        """Metadata of the reference model (the dropout model if any): classes, costs, input."""
        for other in loaded[1:]:
            _check_compatible(self.meta, other.meta)
        if precision not in PRECISIONS:
            raise SamplerError(
                f'unknown precision {precision!r}; expected one of {list(PRECISIONS)}'
            )
        if max_batch is not None and max_batch < 1:
            raise SamplerError(f'max_batch must be positive, got {max_batch}')
        self.device = resolve_device(device)
        self.max_batch = max_batch or DEFAULT_MAX_BATCH.get(self.device.type, 1)
        self.seed = seed
        self.precision = precision
        self.channels_last = channels_last
        self.calibrated = calibrated
        self.temperatures = [m.meta.temperature if calibrated else 1.0 for m in loaded]
        """The temperature of each model: the dropout model's (if any), then the members'."""
        self._dropout_model = None if dropout_model is None else self._prepare(*loaded[0])
        self._bootstrap_models = [self._prepare(*m) for m in bootstrap_models]

    @classmethod
    def from_checkpoints(
        cls,
        dropout_checkpoint: str | os.PathLike[str] | None,
        bootstrap_checkpoints: Sequence[str | os.PathLike[str]],
        **kwargs: Any,
    ) -> Segmenter:
        """Load the models from checkpoint files (``kwargs`` as for :class:`Segmenter`)."""
        dropout = None if dropout_checkpoint is None else load_checkpoint(dropout_checkpoint)
        bootstraps = [load_checkpoint(path) for path in bootstrap_checkpoints]
        return cls(dropout, bootstraps, **kwargs)

    @classmethod
    def default(cls, *, num_bootstraps: int | None = None, **kwargs: Any) -> Segmenter:
        """Load the shipped weights (``default_weights_dir``).

        ``num_bootstraps``: how many bootstrap members to load (default: every shipped one).

        Raises:
            CheckpointError: naming the first checkpoint file that is missing or unusable.

        """
        folder = default_weights_dir()
        members = (
            shipped_bootstrap_checkpoints()
            if num_bootstraps is None
            else [folder / bootstrap_checkpoint(k) for k in range(num_bootstraps)]
        )
        return cls.from_checkpoints(folder / DROPOUT_CHECKPOINT, members, **kwargs)

    @property
    def num_bootstrap_models(self) -> int:
        """Number of ensemble members available (the largest ``num_bootstraps``)."""
        return len(self._bootstrap_models)

    @property
    def has_dropout_model(self) -> bool:
        """Whether ``dropout`` and ``combined`` are available."""
        return self._dropout_model is not None

    def segment(
        self,
        image: npt.NDArray[np.uint8],
        *,
        method: str,
        num_samples: int = 5,
        num_bootstraps: int = 5,
        measure: str = 'cost_std',
        class_costs: npt.ArrayLike | None = None,
        output_size: tuple[int, int] | None = None,
        seed: int | None = None,
        cvar_alpha: float = 0.1,
        class_probabilities: bool = False,
    ) -> Segmentation:
        """Segment ``image`` (H×W×3 uint8 RGB) and estimate the uncertainty of its cost.

        Args:
            image: the input image; resized to the models' input size.
            method: one of :data:`METHODS`.
            num_samples: T, the Monte Carlo dropout passes (``dropout``, ``combined``).
            num_bootstraps: K, the ensemble members used (``bootstrap``, ``combined``).
            measure: one of :data:`riskaware_nav.perception.uncertainty.MEASURES`.
            class_costs: the C class costs; default the models' metadata (Table I).
            output_size: (H, W) of the result; default the image's size. Labels are resized
                nearest-neighbour, V̂ bilinearly, and L recomputed from the resized labels.
            seed: overrides the segmenter's seed for this call.
            cvar_alpha: α of the ``cvar`` measure (see
                :data:`~riskaware_nav.semantics.names.RISK_MEASURES`: with it and
                ``expected_cost``, L is E_Ô[cost], resized bilinearly).
            class_probabilities: also return the mean softmax at the output size (a copy and
                a resize of C channels: only when a caller fuses it).

        Raises:
            SamplerError: an unknown method, T or K out of range, or a method whose models
                this segmenter lacks.
            ValueError: a bad image, measure or class costs.

        """
        started = time.perf_counter()
        costs = (
            self.meta.cost_array if class_costs is None else np.asarray(class_costs, np.float32)
        )
        if costs.shape != (self.meta.num_classes,):
            raise SamplerError(
                f'need {self.meta.num_classes} class costs, got shape {costs.shape}'
            )
        self._check_request(method, num_samples, num_bootstraps)
        if measure == 'cvar' and not 0 < cvar_alpha <= 1:
            raise SamplerError(f'cvar_alpha must be in (0, 1], got {cvar_alpha}')
        layout = torch.channels_last if self.channels_last else torch.contiguous_format
        x = preprocess(image, self.meta).to(self.device).contiguous(memory_format=layout)
        height, width = output_size or image.shape[:2]
        if height < 1 or width < 1:
            raise SamplerError(f'output_size must be positive, got {output_size}')
        seed = self.seed if seed is None else seed
        estimate, count = self._with_oom_retry(
            lambda: self._estimate(x, method, num_samples, num_bootstraps, measure, costs, seed)
        )
        labels = _resize(estimate.labels, (height, width), cv2.INTER_NEAREST)
        class_cost, spread = costs[labels], estimate.uncertainty
        if measure in RISK_MEASURES:
            class_cost, spread = _risk_maps(estimate.mean_probs, costs, measure, cvar_alpha)
            class_cost = _resize(class_cost, (height, width), cv2.INTER_LINEAR)
        uncertainty = _resize(spread, (height, width), cv2.INTER_LINEAR)
        confidence = _resize(estimate.mean_probs.max(axis=0), (height, width), cv2.INTER_LINEAR)
        probabilities = (
            _probabilities(estimate.mean_probs, (height, width)) if class_probabilities else None
        )
        return Segmentation(
            labels,
            class_cost,
            uncertainty,
            method,
            count,
            (time.perf_counter() - started) * 1e3,
            confidence,
            probabilities,
        )

    def _check_request(self, method: str, num_samples: int, num_bootstraps: int) -> None:
        if method not in METHODS:
            raise SamplerError(f'unknown method {method!r}; expected one of {METHODS}')
        if method in ('dropout', 'combined'):
            if self._dropout_model is None:
                raise SamplerError(f'method {method!r} needs a dropout model')
            if num_samples < 1:
                raise SamplerError(f'num_samples must be >= 1, got {num_samples}')
        if method in ('bootstrap', 'combined') and not 1 <= num_bootstraps <= len(
            self._bootstrap_models
        ):
            raise SamplerError(
                f'num_bootstraps must be in 1..{len(self._bootstrap_models)} '
                f'(the loaded members), got {num_bootstraps}'
            )

    def _estimate(
        self,
        x: torch.Tensor,
        method: str,
        num_samples: int,
        num_bootstraps: int,
        measure: str,
        costs: npt.NDArray[np.float32],
        seed: int,
    ) -> tuple[ConfidenceEstimate, int]:
        with torch.inference_mode(), self._autocast():
            if method == 'deterministic':
                model = self._dropout_model or self._bootstrap_models[0]
                running = RunningConfidence(costs, measure=measure)
                running.update_logits(model(x))
                return running.result(), 1
            if method == 'dropout':
                return self._mc_dropout(x, num_samples, measure, costs, seed), num_samples
            ensemble = self._ensemble(x, num_bootstraps, measure, costs)
            if method == 'bootstrap':
                return ensemble, num_bootstraps
            dropout = self._mc_dropout(x, num_samples, measure, costs, seed)
            return combine_conservative([dropout, ensemble], costs), num_samples + num_bootstraps

    def _mc_dropout(
        self,
        x: torch.Tensor,
        num_samples: int,
        measure: str,
        costs: npt.NDArray[np.float32],
        seed: int,
    ) -> ConfidenceEstimate:
        """Algorithm 1: T dropout passes sharing the deterministic prefix, chunk by chunk.

        On CPUs only the middle (the dropout layers, at low resolution) runs batched; the
        high-resolution tail runs pass by pass, whose tensors stay in cache.
        """
        assert self._dropout_model is not None
        model = self._dropout_model
        generator = mask_generator(self.device, seed)
        running = RunningConfidence(costs, measure=measure)
        state = model.prefix(x)
        for start in range(0, num_samples, self.max_batch):
            chunk = min(self.max_batch, num_samples - start)
            middle = model.middle(state.expand(chunk), generator=generator)
            step = 1 if self.device.type == 'cpu' else chunk
            for first in range(0, chunk, step):
                part = middle[first : first + step]
                running.update_logits(model.tail(part, state.expand(len(part))))
        return running.result()

    def _ensemble(
        self, x: torch.Tensor, num_bootstraps: int, measure: str, costs: npt.NDArray[np.float32]
    ) -> ConfidenceEstimate:
        """Algorithm 2: one pass of each of the first K ensemble members."""
        running = RunningConfidence(costs, measure=measure)
        for model in self._bootstrap_models[:num_bootstraps]:
            running.update_logits(model(x))
        return running.result()

    def _with_oom_retry(
        self, run: Callable[[], tuple[ConfidenceEstimate, int]]
    ) -> tuple[ConfidenceEstimate, int]:
        """Run ``run``; on CUDA out-of-memory halve ``max_batch`` and run it again."""
        while True:
            try:
                return run()
            except torch.cuda.OutOfMemoryError:
                if self.max_batch == 1:
                    raise
                torch.cuda.empty_cache()
                self.max_batch //= 2

    def _autocast(self) -> contextlib.AbstractContextManager[object]:
        if self.precision == 'float32':
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=PRECISIONS[self.precision])

    def _prepare(self, model: SegNet, meta: ModelMeta) -> SegNet:
        """Return the inference copy of a model: BatchNorm and 1/T folded, device and layout."""
        folded = fold_batchnorm(model).to(self.device)
        if self.calibrated and meta.temperature != 1.0:
            classifier = folded.classifier
            with torch.no_grad():
                classifier.weight.div_(meta.temperature)
                if classifier.bias is not None:
                    classifier.bias.div_(meta.temperature)
        if self.channels_last:
            # Module.to(memory_format=...) is documented but missing from torch's type stubs.
            folded = folded.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        return folded


def _risk_maps(
    mean_probs: npt.NDArray[np.float32],
    costs: npt.NDArray[np.float32],
    measure: str,
    alpha: float,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """L = E_Ô[cost] and V̂ (0, or CVaR_α − E_Ô[cost] ≥ 0) of a risk measure."""
    expected = expected_cost(mean_probs, costs)
    if measure == 'expected_cost':
        return expected, np.zeros_like(expected)
    return expected, np.maximum(cvar_cost(mean_probs, costs, alpha) - expected, 0)


def _probabilities(
    mean_probs: npt.NDArray[np.float32], size: tuple[int, int]
) -> npt.NDArray[np.float32]:
    """The C×h×w mean softmax as H×W×C at ``size`` (bilinear)."""
    # A copy (ascontiguousarray of a moved axis): the mean may be the next call's running sum.
    probabilities = np.ascontiguousarray(np.moveaxis(mean_probs, 0, -1))
    if probabilities.shape[:2] != size:
        resized = cv2.resize(probabilities, (size[1], size[0]), interpolation=cv2.INTER_LINEAR)
        probabilities = np.asarray(resized)
    return probabilities.reshape(size[0], size[1], -1)


def _resize(array: np.ndarray, size: tuple[int, int], interpolation: int) -> np.ndarray:
    height, width = size
    if array.shape == (height, width):
        return array
    return np.asarray(cv2.resize(array, (width, height), interpolation=interpolation))


def resolve_device(device: str | torch.device, index: int | None = None) -> torch.device:
    """The torch device for 'auto', 'cpu', 'cuda' or 'cuda:N'; SamplerError if unavailable.

    ``index``: the GPU that 'cuda' (or 'auto' on a machine with CUDA) names; None: the current.
    """
    if device == 'auto':
        device = 'cuda' if torch.cuda.is_available() else 'cpu'
    try:
        resolved = torch.device(device)
    except RuntimeError:
        msg = f"device {device!r} is not a torch device (e.g. 'cpu', 'cuda', 'cuda:0')"
        raise SamplerError(msg) from None
    if resolved.type == 'cuda':
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if (resolved.index or 0) >= count:
            msg = f'device {device!r} is not available: torch sees {count} CUDA device(s)'
            raise SamplerError(msg)
        if resolved.index is None and index is not None:
            return torch.device('cuda', index)
    return resolved


def _check_compatible(reference: ModelMeta, other: ModelMeta) -> None:
    for name in ('class_names', 'input_size', 'mean', 'std'):
        if getattr(reference, name) != getattr(other, name):
            raise SamplerError(
                f'models disagree on {name}: {getattr(reference, name)} vs {getattr(other, name)}'
            )
