"""Fixtures for node tests: tiny real checkpoints and a params file that uses them."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml

from riskaware_nav.perception.checkpoint import ModelMeta, save_checkpoint
from ros_harness import FAST_DIAGNOSTICS

TINY_INPUT = (32, 48)


def tiny_checkpoint(path: Path, arch: str, seed: int) -> Path:
    """Save a randomly initialised width-1/32 model (a real checkpoint, just untrained)."""
    torch.manual_seed(seed)
    meta = ModelMeta(arch=arch, width=1 / 32, input_size=TINY_INPUT, training={'seed': seed})
    save_checkpoint(path, meta.build(), meta)
    return path


@pytest.fixture(scope='session')
def tiny_weights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """One tiny Bayesian SegNet and three tiny bootstrap SegNets."""
    folder = tmp_path_factory.mktemp('weights')
    return {
        'dropout_checkpoint': str(tiny_checkpoint(folder / 'dropout.pt', 'bayesian_segnet', 0)),
        'bootstrap_checkpoints': [
            str(tiny_checkpoint(folder / f'boot{k}.pt', 'segnet', k + 1)) for k in range(3)
        ],
    }


@pytest.fixture
def segmentation_params(tmp_path: Path, tiny_weights: dict[str, object]) -> Path:
    """A params file for segmentation_node with the tiny weights and reliable input."""
    params = {
        **tiny_weights,
        'num_bootstraps': 3,
        'image_reliability': 'reliable',
        'frame_id': 'map',
        'resolution': 0.5,
        'diagnostics_period': FAST_DIAGNOSTICS,
    }
    path = tmp_path / 'segmentation_node.yaml'
    path.write_text(yaml.safe_dump({'segmentation_node': {'ros__parameters': params}}))
    return path
