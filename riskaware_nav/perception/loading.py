"""The segmenter of the command-line tools: given checkpoints or the shipped weights."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

from riskaware_nav.perception.checkpoint import bootstrap_checkpoint, default_weights_dir
from riskaware_nav.perception.sampler import Segmenter

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

__all__ = ['load_segmenter']


def load_segmenter(
    checkpoints: Sequence[Path] | None, device: str, *, calibrated: bool = True
) -> Segmenter:
    """Return the segmenter of ``checkpoints``: the Bayesian SegNet, then bootstrap members.

    Without checkpoints: the shipped weights, with every bootstrap member shipped.
    ``calibrated``: apply the models' temperatures (:class:`Segmenter`).
    """
    if checkpoints:
        return Segmenter.from_checkpoints(
            checkpoints[0], checkpoints[1:], device=device, calibrated=calibrated
        )
    folder = default_weights_dir()
    members = itertools.count()
    shipped = next(k for k in members if not (folder / bootstrap_checkpoint(k)).is_file())
    return Segmenter.default(num_bootstraps=shipped, device=device, calibrated=calibrated)
