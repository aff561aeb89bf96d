"""Confidence estimation from stochastic softmax outputs: the paper's Algorithms 1 and 2.

Both algorithms take T softmax outputs O(p, c, t) — T Monte Carlo dropout passes (Algorithm 1)
or T bootstrap ensemble members (Algorithm 2) — and compute the same statistics, so one function,
:func:`confidence_estimate`, implements both. :class:`RunningConfidence` gives the same numbers
pass by pass, on the device and in O(C·H·W) memory, with the other selectable measures
(:data:`MEASURES`), from softmax outputs or straight from logits (:func:`probabilities`);
:func:`combine_conservative` is the paper's suggested per-pixel maximum of two estimates.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

from riskaware_nav.semantics.names import MEASURES, RISK_MEASURES

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

__all__ = [
    'MEASURES',
    'ConfidenceEstimate',
    'RunningConfidence',
    'UncertaintyError',
    'combine_conservative',
    'confidence_estimate',
    'probabilities',
]


class UncertaintyError(ValueError):
    """Softmax outputs or class costs that confidence estimation cannot use."""


class ConfidenceEstimate(NamedTuple):
    """Per-pixel outcome of confidence estimation (image-shaped H×W arrays)."""

    labels: npt.NDArray[np.uint8]
    """Ind(p): argmax over classes of the mean softmax."""
    class_cost: npt.NDArray[np.float32]
    """L(p): cost of the predicted class."""
    uncertainty: npt.NDArray[np.float32]
    """V̂(p): uncertainty of the cost (the paper's measure unless another was asked for)."""
    mean_probs: npt.NDArray[np.float32]
    """Ô(p, c): mean softmax over the T outputs, C×H×W."""


def confidence_estimate(
    probs: npt.NDArray[np.floating] | torch.Tensor,
    class_costs: npt.ArrayLike | torch.Tensor,
) -> ConfidenceEstimate:
    r"""Estimate L(p) and V̂(p) from T softmax outputs (Algorithms 1 and 2 of the paper).

    With O(p, c, t) = ``probs[t, c]`` and cost(c) = ``class_costs[c]``:

    .. math::

        \hat O(p, c) = \frac1T \sum_t O(p, c, t), \qquad
        L(p) = \mathrm{cost}\bigl(\arg\max_c \hat O(p, c)\bigr), \\
        \hat V(p) = \frac1C \sum_c \sqrt{\frac1T \sum_t
            \bigl(\mathrm{cost}(c)\,O(p, c, t) - \mathrm{cost}(c)\,\hat O(p, c)\bigr)^2}.

    Args:
        probs: T×C×H×W softmax outputs (numpy, or a torch tensor on any device; computed there).
        class_costs: the C non-negative class costs.

    Raises:
        UncertaintyError: wrong rank, T = 0, NaN/inf values, negative costs or a class count
            that differs from ``len(class_costs)``.

    """
    outputs, costs = _checked(probs, class_costs)
    mean_probs = outputs.mean(dim=0)  # Ô(p, c)
    labels = _argmax_classes(mean_probs)  # Ind(p)
    class_cost = costs[labels.long()]  # L(p)
    cost_outputs = costs[:, None, None] * outputs  # L(p, c, t)
    std = (cost_outputs - cost_outputs.mean(dim=0)).square().mean(dim=0).sqrt()  # V(L(p, c))
    uncertainty = std.mean(dim=0)  # V̂(L(p))
    return _to_numpy(labels, class_cost, uncertainty, mean_probs)


class RunningConfidence:
    """Accumulate softmax outputs pass by pass and give :func:`confidence_estimate`'s result.

    Keeps per-class running means and sums of squared deviations (Welford's algorithm) on the
    outputs' device: memory O(C·H·W) for any T.

    Args:
        class_costs: the C non-negative class costs.
        measure: the uncertainty measure to report, one of :data:`MEASURES`; for the
            :data:`~riskaware_nav.semantics.names.RISK_MEASURES` V̂ is 0 here (the
            :class:`~riskaware_nav.perception.sampler.Segmenter` makes their maps from
            ``mean_probs``).

    """

    def __init__(
        self, class_costs: npt.ArrayLike | torch.Tensor, *, measure: str = 'cost_std'
    ) -> None:
        if measure not in MEASURES:
            raise UncertaintyError(f'unknown measure {measure!r}; expected one of {MEASURES}')
        self.measure = measure
        self.count = 0
        self._costs = _checked_costs(class_costs)
        self._mean: torch.Tensor | None = None
        self._m2: torch.Tensor | None = None
        self._mean_entropy: torch.Tensor | None = None
        self._scratch: torch.Tensor | None = None
        self._mean_lent = False  # result() handed out the running mean: copy before updating
        self._needs_m2 = measure in ('cost_std', 'cost_variance')

    def update(self, probs: npt.NDArray[np.floating] | torch.Tensor) -> None:
        """Add a batch of B softmax outputs, B×C×H×W (finiteness is checked in :meth:`result`)."""
        batch = self._checked_batch(_checked_outputs(probs, len(self._costs), check_finite=False))
        for output in batch.float():
            self._add(output, scratch=False)

    def update_logits(self, logits: torch.Tensor) -> None:
        """Add the softmax over classes of B×C×H×W logits.

        The same numbers as ``update(probabilities(logits))``. On CPUs, where memory traffic
        bounds both, the softmax of every output goes into one reused buffer and its division is
        fused into the update; on GPUs the batch takes one softmax.
        """
        batch = self._checked_batch(_checked_outputs(logits, len(self._costs), check_finite=False))
        if batch.device.type != 'cpu':
            for output in batch.float().softmax(dim=1):
                self._add(output, scratch=True)
            return
        for output in (batch[i : i + 1].float() for i in range(len(batch))):
            if self._scratch is None or self._scratch.shape != output.shape:
                self._scratch = torch.empty_like(output)
            needs_output = self._mean is None or self.measure == 'mutual_information'
            parts = None if needs_output else _exp_and_total(output, out=self._scratch)
            if parts is None:  # also when not channels_last or beyond exp's range
                self._add(probabilities(output, out=self._scratch)[0], scratch=True)
            else:
                self._add_exp(*parts)

    def _add_exp(self, exp: torch.Tensor, total: torch.Tensor) -> None:
        """Add the output exp / total (1×C×H×W by 1×1×H×W) after the first; overwrites exp."""
        mean = self._own_mean()
        self.count += 1
        neg_delta = torch.addcdiv(mean, exp[0], total[0], value=-1, out=exp[0])
        if self._m2 is not None:
            self._m2.addcmul_(neg_delta, neg_delta, value=(self.count - 1) / self.count)
        mean.sub_(neg_delta, alpha=1 / self.count)

    def _checked_batch(self, batch: torch.Tensor) -> torch.Tensor:
        if self._mean is not None and batch.shape[1:] != self._mean.shape:
            raise UncertaintyError(
                f'outputs of shape {tuple(batch.shape[1:])} after {tuple(self._mean.shape)}'
            )
        return batch

    def _add(self, output: torch.Tensor, *, scratch: bool) -> None:
        """Add one C×H×W output; ``scratch``: it may be overwritten."""
        self.count += 1
        entropy = _entropy(output, dim=0) if self.measure == 'mutual_information' else None
        if self._mean is None:
            self._costs = self._costs.to(output.device)
            self._mean = output.clone()
            self._m2 = torch.zeros_like(output) if self._needs_m2 else None
            self._mean_entropy = entropy
            return
        mean = self._own_mean()
        delta = output.sub_(mean) if scratch else output - mean
        if self._m2 is not None:  # M2 += delta·(output - new mean) = delta²·(n-1)/n
            self._m2.addcmul_(delta, delta, value=(self.count - 1) / self.count)
        mean.add_(delta, alpha=1 / self.count)
        if self._mean_entropy is not None and entropy is not None:
            self._mean_entropy.lerp_(entropy, 1 / self.count)

    def _own_mean(self) -> torch.Tensor:
        """The running mean to update, copied first if :meth:`result` handed it out."""
        assert self._mean is not None
        if self._mean_lent:
            self._mean, self._mean_lent = self._mean.clone(), False
        return self._mean

    def result(self) -> ConfidenceEstimate:
        """Return the estimate over all outputs added so far.

        Its ``mean_probs`` is read-only: on CPUs it is the running mean itself, which the next
        update copies before changing it.
        """
        if self._mean is None:
            raise UncertaintyError('no softmax outputs were added')
        mean_probs = self._mean
        labels = _argmax_classes(mean_probs)
        class_cost = self._costs[labels.long()]
        if self.measure == 'entropy':
            uncertainty = _entropy(mean_probs, dim=0)
        elif self.measure == 'max_prob':
            uncertainty = class_cost * (1 - mean_probs.amax(dim=0))
        elif self.measure in RISK_MEASURES:
            uncertainty = torch.zeros_like(class_cost)
        elif self.measure == 'mutual_information':
            assert self._mean_entropy is not None
            uncertainty = (_entropy(mean_probs, dim=0) - self._mean_entropy).clamp_(min=0)
        else:
            assert self._m2 is not None  # M2 ≥ 0: Welford only adds non-negative terms
            num_classes = len(self._costs)
            if self.measure == 'cost_std':  # mean over c of cost(c)·sqrt(M2(c) / T)
                weights = self._costs / (num_classes * self.count**0.5)
                spread = self._m2.sqrt()
            else:  # mean over c of cost(c)²·M2(c) / T
                weights = self._costs.square() / (num_classes * self.count)
                spread = self._m2
            with torch.autocast(spread.device.type, enabled=False):  # keep float32
                uncertainty = torch.einsum('c,chw->hw', weights, spread)
        # Both are non-negative and bounded: their totals are finite exactly when each value is.
        if not torch.isfinite(uncertainty.sum() + mean_probs.sum()):
            raise UncertaintyError('probs contained NaN or infinite values')
        estimate = _to_numpy(labels, class_cost, uncertainty, mean_probs)
        estimate.mean_probs.flags.writeable = False
        self._mean_lent = True
        return estimate


def combine_conservative(
    estimates: Sequence[ConfidenceEstimate], class_costs: npt.ArrayLike
) -> ConfidenceEstimate:
    """Combine estimates (e.g. dropout and bootstrap) conservatively, as the paper suggests.

    V̂ is the per-pixel maximum of the estimates' uncertainties; the labels are the argmax of the
    average of their mean softmax outputs (each estimate weighted equally), and L their cost.
    """
    if not estimates:
        raise UncertaintyError('nothing to combine')
    costs = np.asarray(_checked_costs(class_costs).numpy())
    mean_probs = np.stack([e.mean_probs for e in estimates]).mean(axis=0, dtype=np.float32)
    if mean_probs.shape[0] != len(costs):
        raise UncertaintyError(f'{mean_probs.shape[0]} classes but {len(costs)} class costs')
    labels = mean_probs.argmax(axis=0).astype(np.uint8)
    uncertainty = np.max([e.uncertainty for e in estimates], axis=0).astype(np.float32)
    return ConfidenceEstimate(labels, costs[labels], uncertainty, mean_probs)


def probabilities(logits: torch.Tensor, *, out: torch.Tensor | None = None) -> torch.Tensor:
    """Return the softmax over classes (dim 1) of N×C×H×W logits, in float32 and their layout.

    ``out``: a float32 tensor of the logits' shape and layout to write the result into (not
    the logits' own memory).

    On CPUs torch's softmax over the channels of a channels_last tensor first converts it to
    NCHW, which costs more than the softmax. There it is computed as exp(z) / Σ exp(z) with the
    channel sum as a 1×1 convolution (about 2× faster): exact in float32 unless exp overflows or
    the sum underflows (logits beyond about ±87), for which it falls back to torch's softmax.
    """
    z = logits.float()
    if out is not None and out.untyped_storage().data_ptr() == z.untyped_storage().data_ptr():
        raise UncertaintyError('out must not share memory with the logits')
    parts = _exp_and_total(z, out=out)
    if parts is None:
        return z.softmax(dim=1) if out is None else out.copy_(z.softmax(dim=1))
    exp, total = parts
    return exp.div_(total)


def _exp_and_total(
    z: torch.Tensor, *, out: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor] | None:
    """exp(z) and its sum over dim 1 for a channels_last CPU float32 z; None: use softmax."""
    if z.device.type != 'cpu' or not z.is_contiguous(memory_format=torch.channels_last):
        return None
    with torch.autocast('cpu', enabled=False):
        exp = z.exp() if out is None else torch.exp(z, out=out)
        total = F.conv2d(exp, z.new_ones((1, z.shape[1], 1, 1)))
    low, high = torch.aminmax(total)  # NaN fails both comparisons
    if not (low > 1e-30 and high < float('inf')):
        return None
    return exp, total


def _argmax_classes(probs: torch.Tensor) -> torch.Tensor:
    """Return the uint8 index of the largest value along dim 0 (the first one on ties).

    On CPUs torch's reduction over dim 0 is fast only when that dim is the innermost in memory
    (channels_last); otherwise a loop over the classes is several times faster.
    """
    if probs.device.type != 'cpu' or probs.stride(0) == 1:
        return probs.max(dim=0).indices.to(torch.uint8)
    best = probs[0].clone()
    labels = torch.zeros(probs.shape[1:], dtype=torch.uint8, device=probs.device)
    for c in range(1, probs.shape[0]):
        better = probs[c] > best
        labels.masked_fill_(better, c)
        torch.maximum(best, probs[c], out=best)
    return labels


def _entropy(probs: torch.Tensor, *, dim: int) -> torch.Tensor:
    """Shannon entropy in nats along ``dim`` (0·log 0 = 0)."""
    plogp: torch.Tensor = torch.special.xlogy(probs, probs)
    return -plogp.sum(dim=dim)


def _checked_costs(class_costs: npt.ArrayLike | torch.Tensor) -> torch.Tensor:
    if isinstance(class_costs, torch.Tensor):
        costs = class_costs.detach().to('cpu', torch.float32)
    else:
        costs = torch.from_numpy(np.array(class_costs, dtype=np.float32))
    if costs.ndim != 1 or not 1 <= len(costs) <= 256:
        raise UncertaintyError(
            f'class_costs must be 1-D with 1..256 values, got shape {tuple(costs.shape)}'
        )
    if not torch.isfinite(costs).all() or (costs < 0).any():
        raise UncertaintyError(
            f'class costs must be finite and non-negative, got {costs.tolist()}'
        )
    return costs


def _checked_outputs(
    probs: npt.NDArray[np.floating] | torch.Tensor, num_classes: int, *, check_finite: bool = True
) -> torch.Tensor:
    outputs = probs if isinstance(probs, torch.Tensor) else torch.from_numpy(np.asarray(probs))
    if outputs.ndim != 4:
        raise UncertaintyError(f'probs must be T×C×H×W, got shape {tuple(outputs.shape)}')
    if outputs.shape[0] == 0:
        raise UncertaintyError('probs holds no outputs (T = 0)')
    if not outputs.is_floating_point():
        raise UncertaintyError(f'probs must be floating point, got {outputs.dtype}')
    if outputs.shape[1] != num_classes:
        raise UncertaintyError(
            f'probs has {outputs.shape[1]} classes but {num_classes} class costs'
        )
    if check_finite and not torch.isfinite(outputs).all():
        raise UncertaintyError('probs contains NaN or infinite values')
    return outputs


def _checked(
    probs: npt.NDArray[np.floating] | torch.Tensor, class_costs: npt.ArrayLike | torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    costs = _checked_costs(class_costs)
    outputs = _checked_outputs(probs, len(costs))
    if outputs.dtype == torch.float16 or outputs.dtype == torch.bfloat16:
        outputs = outputs.float()
    return outputs, costs.to(device=outputs.device, dtype=outputs.dtype)


def _to_numpy(
    labels: torch.Tensor,
    class_cost: torch.Tensor,
    uncertainty: torch.Tensor,
    mean_probs: torch.Tensor,
) -> ConfidenceEstimate:
    def host(t: torch.Tensor, dtype: type[np.generic]) -> np.ndarray:
        return np.asarray(t.detach().cpu().numpy(), dtype=dtype)

    return ConfidenceEstimate(
        host(labels, np.uint8),
        host(class_cost, np.float32),
        host(uncertainty, np.float32),
        host(mean_probs, np.float32),
    )
