"""Measure the figures of MODEL_CARD.md for the shipped weights.

Usage (from the repository root, after generating the held-out sets as the card says)::

    scripts/with_env.sh python scripts/model_card_figures.py \
        --in-domain data/synth_aeroscapes_test --shifted data/synth_shifted \
        --frame test/fixtures/aeroscapes/frame_852x480.jpg

For each held-out set it prints pixel accuracy and mean IoU of the deterministic Bayesian SegNet,
of MC dropout (T passes) and of the bootstrap ensemble (K members), and the mean V̂ (the paper's
cost-standard-deviation measure) on misclassified and on correct pixels, at the model input size.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    bootstrap_checkpoint,
    default_weights_dir,
)
from riskaware_nav.perception.sampler import Segmenter
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, IGNORE_LABEL, NUM_CLASSES
from riskaware_nav.training.dataset import load_sample, read_ids
from riskaware_nav.training.scores import scores


def _auroc(wrong: np.ndarray, right: np.ndarray) -> float:
    """Probability that a random misclassified pixel has higher V̂ than a random correct one."""
    values = np.concatenate([wrong, right])
    ranks = np.empty(len(values))
    ranks[np.argsort(values, kind='stable')] = np.arange(1, len(values) + 1)
    return float(
        (ranks[: len(wrong)].sum() - len(wrong) * (len(wrong) + 1) / 2) / (len(wrong) * len(right))
    )


def measure_set(segmenter: Segmenter, root: Path, count: int, samples: int, members: int) -> None:
    """Print accuracy and V̂ on wrong vs correct pixels for one held-out set."""
    size = segmenter.meta.input_size
    ids = read_ids(root, 'trn')[:count]
    methods: dict[str, dict[str, Any]] = {
        'deterministic': {'method': 'deterministic'},
        f'dropout T={samples}': {'method': 'dropout', 'num_samples': samples},
    }
    if members:
        methods[f'bootstrap K={members}'] = {'method': 'bootstrap', 'num_bootstraps': members}
    confusion = {name: np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64) for name in methods}
    wrong: dict[str, list[np.ndarray]] = {name: [] for name in methods}
    right: dict[str, list[np.ndarray]] = {name: [] for name in methods}
    class_v = {name: np.zeros(NUM_CLASSES) for name in methods}
    for sample_id in ids:
        image, label = load_sample(root, sample_id, size)
        keep = label != IGNORE_LABEL
        for name, kwargs in methods.items():
            result = segmenter.segment(image, output_size=size, **kwargs)
            truth, predicted = label[keep].astype(np.int64), result.labels[keep].astype(np.int64)
            confusion[name] += np.bincount(
                truth * NUM_CLASSES + predicted, minlength=NUM_CLASSES**2
            ).reshape(NUM_CLASSES, NUM_CLASSES)
            hit = truth == predicted
            wrong[name].append(result.uncertainty[keep][~hit])
            right[name].append(result.uncertainty[keep][hit])
            class_v[name] += np.bincount(truth, result.uncertainty[keep], NUM_CLASSES)
    print(f'\n{root} ({len(ids)} images at {size[0]}x{size[1]})')
    print(f'  {"method":<16}{"pixel acc":>10}{"mIoU":>8}  V̂ on wrong / right pixels, ratio, AUROC')
    for name in methods:
        figures = scores(confusion[name])
        line = f'  {name:<16}{figures.pixel_accuracy:10.4f}{figures.mean_iou:8.4f}'
        w, r = np.concatenate(wrong[name]), np.concatenate(right[name])
        if name != 'deterministic' and len(w) and len(r):
            line += (
                f'  {w.mean():.3f} / {r.mean():.3f}, {w.mean() / r.mean():.2f}, {_auroc(w, r):.3f}'
            )
        print(line)
    matrix = confusion[f'dropout T={samples}']
    stochastic = [name for name in methods if name != 'deterministic']
    print(f'  dropout recall per labelled class; mean V̂ by true class ({", ".join(stochastic)}):')
    for c in np.flatnonzero(matrix.sum(axis=1)):
        top = np.argsort(matrix[c])[::-1][:3]
        mix = ', '.join(
            f'{AEROSCAPES_CLASSES[k]} {matrix[c, k] / matrix[c].sum():.2f}'
            for k in top
            if matrix[c, k]
        )
        v = ' / '.join(f'{class_v[name][c] / matrix[c].sum():.2f}' for name in stochastic)
        print(f'    {AEROSCAPES_CLASSES[c]:<13} -> {mix}; V̂ {v}')


def measure_frame(segmenter: Segmenter, path: Path, samples: int, members: int) -> None:
    """Print what the models predict on a real frame, and its mean V̂."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise OSError(f'cannot read {path}')
    image = np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), np.uint8)
    print(f'\n{path} ({image.shape[1]}x{image.shape[0]})')
    requests: list[dict[str, Any]] = [{'method': 'dropout', 'num_samples': samples}]
    if members:
        requests.append({'method': 'bootstrap', 'num_bootstraps': members})
    for kwargs in requests:
        result = segmenter.segment(image, output_size=segmenter.meta.input_size, **kwargs)
        share = np.bincount(result.labels.ravel(), minlength=NUM_CLASSES) / result.labels.size
        top = ', '.join(
            f'{AEROSCAPES_CLASSES[c]} {share[c]:.2f}'
            for c in np.argsort(share)[::-1]
            if share[c] >= 0.01
        )
        print(f'  {kwargs["method"]:<10} mean V̂ {result.uncertainty.mean():.3f}; predicted: {top}')


def main() -> None:
    """Parse the arguments and print all figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--weights', type=Path, default=default_weights_dir())
    parser.add_argument('--in-domain', type=Path, required=True)
    parser.add_argument('--shifted', type=Path, required=True)
    parser.add_argument('--frame', type=Path)
    parser.add_argument('--count', type=int, default=200, help='images per held-out set')
    parser.add_argument('--samples', type=int, default=5, help='T dropout passes')
    parser.add_argument('--members', type=int, default=5, help='K bootstrap members')
    args = parser.parse_args()
    torch.set_num_threads(1)
    segmenter = Segmenter.from_checkpoints(
        args.weights / DROPOUT_CHECKPOINT,
        [args.weights / bootstrap_checkpoint(k) for k in range(args.members)],
        device='auto',
        seed=0,
    )
    for root in (args.in_domain, args.shifted):
        measure_set(segmenter, root, args.count, args.samples, args.members)
    if args.frame is not None:
        measure_frame(segmenter, args.frame, args.samples, args.members)


if __name__ == '__main__':
    main()
