from __future__ import annotations

import hashlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from riskaware_nav.cli import main
from riskaware_nav.perception.checkpoint import load_checkpoint
from riskaware_nav.synthesis.synth import write_dataset
from riskaware_nav.training.dataset import dataset_split
from riskaware_nav.training.loop import (
    TrainConfig,
    TrainingError,
    bootstrap_ids,
    median_frequency_weights,
    train,
)
from torchvision_vgg import VGG16_CFG, vgg_state

SIZE = (48, 64)


pytestmark = pytest.mark.usefixtures('one_torch_thread')


@pytest.fixture(scope='module')
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight tiny synthetic frames: six trn, two val."""
    root = tmp_path_factory.mktemp('synth')
    write_dataset(root, 8, seed=0, size=SIZE, val_fraction=0.25)
    return root


def _config(data: Path, out: Path, **kwargs) -> TrainConfig:
    args = {'arch': 'segnet', 'width': 1 / 16, 'input_size': SIZE, 'epochs': 2, 'lr': 1e-2}
    return TrainConfig(data=data, out=out, **{**args, **kwargs})


def test_median_frequency_weights_follow_segnet():
    # class 0 fills image 0 and half of image 1; class 1 the other half; class 2 never occurs.
    counts = np.array([[100, 0, 0], [50, 50, 0]])
    frequency = np.array([150 / 200, 50 / 100])  # pixels / pixels of the images holding the class
    expected = np.median(frequency) / frequency
    assert median_frequency_weights(counts) == pytest.approx([*expected, 0.0])
    assert median_frequency_weights(counts, power=0.5) == pytest.approx([*np.sqrt(expected), 0.0])
    assert median_frequency_weights(counts, max_weight=1.1)[1] == pytest.approx(1.1)


def test_bootstrap_resamples_with_replacement_and_differs_per_member():
    ids = [f'{i:03d}' for i in range(50)]
    members = [bootstrap_ids(ids, k, seed=0) for k in range(3)]
    for member in members:
        assert len(member) == len(ids)
        assert set(member) <= set(ids)
        assert len(set(member)) < len(ids)  # some ids drawn twice, some left out
    assert len({tuple(m) for m in members}) == 3
    assert bootstrap_ids(ids, 1, seed=0) == members[1]
    assert bootstrap_ids(ids, 1, seed=1) != members[1]


def test_a_few_training_steps_lower_the_loss_and_keep_the_best_checkpoint(data, tmp_path):
    ids = ('000000', '000001')
    out = tmp_path / 'model.pt'
    trained = train(
        _config(data, out, epochs=6, batch_size=2), out, ids, ('000006',), progress=False
    )
    losses = [row[1] for row in trained.history]
    assert losses[-1] < losses[0]
    meta = load_checkpoint(out).meta
    assert meta == trained.meta
    best = max(trained.history, key=lambda row: row[3])
    assert meta.training['best_epoch'] == best[0]
    assert meta.metrics['val_pixel_accuracy'] == pytest.approx(best[3], abs=1e-5)
    assert meta.training['command'].startswith(f'riskaware-nav train --data {data} --out {out}')
    assert meta.input_size == SIZE and meta.width == 1 / 16
    assert not (tmp_path / 'model.pt.resume').exists()


def test_the_cli_trains_k_bootstrap_members_on_their_own_resamples(data, tmp_path, capsys):
    args = ['train', '--data', str(data), '--out', str(tmp_path), '--model', 'segnet']
    args += ['--width', '0.0625', '--input-size', '48x64', '--epochs', '1', '--bootstrap', '2']
    assert main([*args, '--quiet']) == 0
    metas = [load_checkpoint(tmp_path / f'bootstrap_{k}.pt').meta for k in range(2)]
    for k, meta in enumerate(metas):
        assert meta.arch == 'segnet'
        assert meta.training['bootstrap_member'] == k
        assert meta.training['train_images'] == 6
        assert '--bootstrap 2' in meta.training['command']
        assert 0.0 <= meta.metrics['val_pixel_accuracy'] <= 1.0
    assert metas[0].training['class_frequency'] != metas[1].training['class_frequency']
    assert 'val pixel accuracy' in capsys.readouterr().out


def test_an_interrupted_run_resumes_from_its_last_epoch(data, tmp_path):
    out = tmp_path / 'model.pt'
    state = tmp_path / 'model.pt.resume'
    command = ['train', '--data', str(data), '--out', str(out), '--model', 'segnet']
    command += ['--width', '0.0625', '--input-size', '48x64', '--epochs', '40', '--quiet']
    code = f'import sys; from riskaware_nav.cli import main; sys.exit(main({command!r}))'
    env = {**os.environ, 'OMP_NUM_THREADS': '1'}
    child = subprocess.Popen([sys.executable, '-c', code], env=env, stdout=subprocess.PIPE)
    try:
        for _ in range(600):
            if state.exists() or child.poll() is not None:
                break
            time.sleep(0.05)
        child.send_signal(signal.SIGINT)
        assert child.wait(timeout=60) == 130
    finally:
        child.kill()
    saved = torch.load(state, weights_only=True)
    done = saved['epoch']
    assert 1 <= done < 40
    config = _config(data, out, epochs=done + 1, width=1 / 16)
    split = dataset_split(data)
    trained = train(config, out, split.train, split.val, resume=True, progress=False)
    assert len(trained.history) == done + 1
    assert trained.history[:done] == saved['history']
    assert not state.exists()


def test_impossible_arguments_are_rejected(data, tmp_path):
    with pytest.raises(TrainingError, match='unknown model'):
        _config(data, tmp_path / 'm.pt', arch='unet')
    with pytest.raises(TrainingError, match='epochs and batch size must be positive'):
        _config(data, tmp_path / 'm.pt', epochs=0)


@pytest.mark.parametrize(('precision', 'dtype'), [('bf16', 'bfloat16'), ('fp16', 'float16')])
def test_mixed_precision_trains_on_the_cpu_and_is_recorded(data, tmp_path, precision, dtype):
    out = tmp_path / 'model.pt'
    config = _config(data, out, epochs=2, batch_size=2, precision=precision)
    trained = train(config, out, ('000000', '000001'), ('000006',), progress=False)
    assert all(math.isfinite(row[1]) for row in trained.history)
    assert trained.meta.training['precision'] == dtype
    assert f'--precision {precision}' in trained.meta.training['command']
    assert load_checkpoint(out).model.encoder[0][0][0].weight.dtype == torch.float32


def test_the_encoder_starts_from_vgg16_weights_recorded_by_name_and_sha256(data, tmp_path, capsys):
    weights = tmp_path / 'vgg16-397923af.pth'
    state = vgg_state(VGG16_CFG, batch_norm=False)
    torch.save(state, weights)
    out = tmp_path / 'model.pt'
    args = ['train', '--data', str(data), '--out', str(out), '--model', 'segnet']
    args += ['--input-size', '48x64', '--epochs', '1', '--encoder-weights', str(weights)]
    assert main([*args, '--width', '1', '--lr', '0', '--quiet']) == 0  # lr 0: weights stay
    loaded = load_checkpoint(out)
    assert loaded.meta.training['encoder_weights'] == {
        'file': 'vgg16-397923af.pth',
        'sha256': hashlib.sha256(weights.read_bytes()).hexdigest(),
        'variant': 'vgg16',
    }
    assert f'--encoder-weights {weights}' in loaded.meta.training['command']
    last = loaded.model.encoder[4][2]
    assert torch.equal(last[0].weight, state['features.28.weight'])
    assert torch.equal(last[1].bias, state['features.28.bias'])
    capsys.readouterr()
    assert main([*args, '--width', '0.5', '--quiet']) == 2
    error = capsys.readouterr().err
    assert error.count('\n') == 1
    assert "need --width 1 (VGG16's channels), got width 0.5" in error


def test_an_image_a_worker_cannot_decode_is_one_line_and_exit_status_2(tmp_path, capsys):
    root = tmp_path / 'data'
    write_dataset(root, 4, seed=0, size=SIZE, val_fraction=0.25)
    (root / 'JPEGImages' / '000001.jpg').write_bytes(b'not a jpeg')
    args = ['train', '--data', str(root), '--out', str(tmp_path / 'm.pt'), '--model', 'segnet']
    args += ['--width', '0.0625', '--input-size', '48x64', '--epochs', '1', '--workers', '1']
    assert main([*args, '--quiet']) == 2
    error = capsys.readouterr().err
    assert error == (
        f"riskaware-nav train: error: {root}: id '000001': missing or unreadable "
        'JPEGImages/000001.jpg\n'
    )
