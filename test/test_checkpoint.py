from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    CheckpointError,
    ModelMeta,
    bootstrap_checkpoint,
    default_weights_dir,
    load_checkpoint,
    preprocess,
    save_checkpoint,
)
from riskaware_nav.perception.model import bayesian_segnet, segnet
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS

TINY = 1 / 16


pytestmark = pytest.mark.usefixtures('one_torch_thread', 'torch_seed')


@pytest.fixture
def meta() -> ModelMeta:
    return ModelMeta(
        arch='bayesian_segnet',
        width=TINY,
        input_size=(64, 96),
        training={'dataset': 'synthetic', 'epochs': 2, 'seed': 0},
        metrics={'test_accuracy': 0.5},
    )


@pytest.fixture
def saved(tmp_path, meta):
    model = bayesian_segnet(width=TINY)
    model.train()
    model(torch.randn(2, 3, 64, 96))  # non-trivial BatchNorm statistics
    path = tmp_path / 'model.pt'
    save_checkpoint(path, model, meta)
    return path, model.eval()


def test_round_trip_restores_weights_and_metadata(saved, meta):
    path, model = saved
    loaded = load_checkpoint(path)
    assert loaded.meta == meta
    assert not loaded.model.training
    x = torch.randn(1, 3, 64, 96)
    torch.testing.assert_close(loaded.model(x), model(x), rtol=0, atol=0)
    assert len(loaded.model.dropout) == 6


def test_metadata_defaults_are_the_papers_classes_and_costs():
    meta = ModelMeta(arch='segnet', width=0.125)
    assert meta.class_names == AEROSCAPES_CLASSES
    np.testing.assert_array_equal(meta.cost_array, DEFAULT_CLASS_COSTS)
    assert meta.input_size == (360, 480)


def test_metadata_json_round_trip_normalises_sequences():
    meta = ModelMeta(arch='segnet', width=0.25, class_costs=DEFAULT_CLASS_COSTS, input_size=[8, 9])
    assert isinstance(meta.class_costs, tuple)
    assert ModelMeta.from_json(meta.to_json()) == meta
    assert json.loads(meta.to_json())['input_size'] == [8, 9]


def test_temperature_survives_a_checkpoint_round_trip(tmp_path, meta):
    calibrated = dataclasses.replace(meta, temperature=1.75)
    save_checkpoint(tmp_path / 'calibrated.pt', bayesian_segnet(width=TINY), calibrated)
    assert load_checkpoint(tmp_path / 'calibrated.pt').meta.temperature == 1.75
    assert ModelMeta.from_json(calibrated.to_json()) == calibrated


def test_metadata_without_a_temperature_is_uncalibrated():
    text = json.loads(ModelMeta(arch='segnet', width=0.25).to_json())
    del text['temperature']  # a checkpoint written before temperature scaling
    assert ModelMeta.from_json(json.dumps(text)).temperature == 1.0


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'arch': 'unet'}, 'unknown arch'),
        ({'num_classes': 3}, 'num_classes=3'),
        ({'input_size': (0, 4)}, 'input_size'),
        ({'std': (1.0, 0.0, 1.0)}, 'std'),
        ({'temperature': 0.0}, 'temperature must be finite and > 0'),
        ({'temperature': float('nan')}, 'temperature must be finite and > 0'),
        ({'temperature': float('inf')}, 'temperature must be finite and > 0'),
    ],
)
def test_inconsistent_metadata_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ModelMeta(**{'arch': 'segnet', 'width': 1.0, **kwargs})


def test_saving_a_model_that_contradicts_its_metadata_fails(tmp_path, meta):
    with pytest.raises(CheckpointError, match='does not match metadata'):
        save_checkpoint(tmp_path / 'x.pt', segnet(width=TINY), meta)
    assert not (tmp_path / 'x.pt').exists()


def test_missing_file_is_named(tmp_path):
    with pytest.raises(CheckpointError, match=r'nothere\.pt: file not found'):
        load_checkpoint(tmp_path / 'nothere.pt')


def test_truncated_file_is_reported(saved):
    path, _ = saved
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r'model\.pt: unreadable'):
        load_checkpoint(path)


def test_garbage_file_is_reported(tmp_path):
    path = tmp_path / 'garbage.pt'
    path.write_bytes(b'not a checkpoint at all' * 10)
    with pytest.raises(CheckpointError, match=r'garbage\.pt: not a weights-only'):
        load_checkpoint(path)


def test_pickled_objects_are_never_unpickled(tmp_path):
    path = tmp_path / 'evil.pt'
    torch.save({'format': 'riskaware_nav.checkpoint', 'object': np.dtype('float32')}, path)
    with pytest.raises(CheckpointError, match='not a weights-only torch file'):
        load_checkpoint(path)


def test_plain_state_dict_is_the_wrong_format(tmp_path):
    path = tmp_path / 'plain.pt'
    torch.save(segnet(width=TINY).state_dict(), path)
    with pytest.raises(CheckpointError, match=r'not a riskaware_nav\.checkpoint file'):
        load_checkpoint(path)


def test_weights_that_do_not_fit_the_metadata_are_listed(tmp_path, meta):
    path = tmp_path / 'mismatch.pt'
    save_checkpoint(path, bayesian_segnet(width=TINY), meta)
    payload = torch.load(path, weights_only=True)
    payload['meta'] = json.dumps({**json.loads(payload['meta']), 'width': 1 / 8})
    del payload['state_dict']['classifier.bias']
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r'missing keys classifier\.bias.*shape mismatch'):
        load_checkpoint(path)


def test_bad_metadata_is_reported(tmp_path, meta):
    path = tmp_path / 'badmeta.pt'
    save_checkpoint(path, bayesian_segnet(width=TINY), meta)
    payload = torch.load(path, weights_only=True)
    payload['meta'] = json.dumps({**json.loads(payload['meta']), 'colour': 'red'})
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"bad metadata: unknown metadata keys \['colour'\]"):
        load_checkpoint(path)


def test_shipped_checkpoint_names_live_in_the_perception_weights_folder():
    assert default_weights_dir().name == 'weights'
    assert default_weights_dir().parent.name == 'perception'
    assert DROPOUT_CHECKPOINT == 'bayesian_segnet.pt'
    assert bootstrap_checkpoint(4) == 'bootstrap_4.pt'


def test_preprocess_resizes_and_normalises(meta):
    image = np.full((30, 40, 3), (255, 0, 128), dtype=np.uint8)
    x = preprocess(image, meta)
    assert x.shape == (1, 3, 64, 96)
    assert x.dtype == torch.float32
    expected = (np.array([1.0, 0.0, 128 / 255]) - meta.mean) / meta.std
    np.testing.assert_allclose(x[0, :, 10, 10].numpy(), expected, rtol=1e-5)


@pytest.mark.parametrize(
    'image', [np.zeros((4, 4, 3), dtype=np.float32), np.zeros((4, 4), dtype=np.uint8)]
)
def test_preprocess_rejects_non_rgb_uint8(image, meta):
    with pytest.raises(ValueError, match='uint8 RGB'):
        preprocess(image, meta)


def test_a_text_file_that_trips_the_unpickler_is_reported(tmp_path):
    path = tmp_path / 'passwd'
    path.write_text('root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1::/usr/sbin:/bin/sh\n')
    with pytest.raises(CheckpointError, match=r'passwd: unreadable'):
        load_checkpoint(path)
