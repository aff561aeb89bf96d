"""The shipped checkpoints: present, small, described, and as accurate as they say."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch.utils.data import DataLoader

from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    bootstrap_checkpoint,
    default_weights_dir,
    load_checkpoint,
    shipped_bootstrap_checkpoints,
)
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES
from riskaware_nav.synthesis.synth import write_dataset
from riskaware_nav.training.dataset import AeroscapesDataset
from riskaware_nav.training.scores import evaluate

WEIGHTS = default_weights_dir()
MEMBERS = max(5, len(shipped_bootstrap_checkpoints()))  # at least the five the card promises
SHIPPED = [DROPOUT_CHECKPOINT, *(bootstrap_checkpoint(k) for k in range(MEMBERS))]
TRAINING_VAL = (0, 960)  # seed and first index of the val images the models were selected on
CHECK_IMAGES = 16

pytestmark = [
    pytest.mark.usefixtures('one_torch_thread'),
    pytest.mark.skipif(
        not all((WEIGHTS / name).is_file() for name in SHIPPED),
        reason='the shipped weights are not trained yet (see their MODEL_CARD.md)',
    ),
]


@pytest.fixture(scope='module')
def check_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first validation images of the shipped models' training data, regenerated."""
    root = tmp_path_factory.mktemp('val')
    seed, first = TRAINING_VAL
    write_dataset(root, CHECK_IMAGES, seed=seed, val_fraction=0, first=first)
    return root


def test_the_shipped_weights_total_at_most_30_mb():
    assert sum((WEIGHTS / name).stat().st_size for name in SHIPPED) <= 30e6


@pytest.mark.parametrize('name', SHIPPED)
def test_a_shipped_checkpoint_describes_its_model_and_training(name):
    meta = load_checkpoint(WEIGHTS / name).meta
    assert meta.arch == ('bayesian_segnet' if name == DROPOUT_CHECKPOINT else 'segnet')
    assert meta.class_names == AEROSCAPES_CLASSES
    assert meta.input_size == (180, 240)
    assert meta.training['command'].startswith('riskaware-nav train --data data/synth_aeroscapes')
    member = None if name == DROPOUT_CHECKPOINT else int(name[len('bootstrap_') : -len('.pt')])
    assert meta.training['bootstrap_member'] == member
    assert set(meta.metrics['val_class_iou']) == set(AEROSCAPES_CLASSES)


@pytest.mark.parametrize('name', SHIPPED)
def test_a_shipped_checkpoint_reproduces_its_validation_accuracy(name, check_set):
    model, meta = load_checkpoint(WEIGHTS / name)
    ids = [f'{TRAINING_VAL[1] + i:06d}' for i in range(CHECK_IMAGES)]
    loader = DataLoader(AeroscapesDataset(check_set, ids, meta), batch_size=8)
    accuracy = evaluate(model, loader, torch.device('cpu')).pixel_accuracy
    assert accuracy == pytest.approx(meta.metrics['val_pixel_accuracy'], abs=0.04)
