from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import riskaware_nav
from riskaware_nav.cli import main
from riskaware_nav.perception.checkpoint import load_checkpoint
from riskaware_nav.synthesis.synth import write_dataset

SIZE = (32, 48)
TOOL = Path(__file__).parent / 'tools' / 'ddp_train.py'

pytestmark = pytest.mark.usefixtures('one_torch_thread')


@pytest.fixture(scope='module')
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Ten tiny synthetic frames: eight trn, two val."""
    root = tmp_path_factory.mktemp('synth')
    write_dataset(root, 10, seed=0, size=SIZE, val_fraction=0.2)
    return root


def _torchrun_command(*args: str) -> tuple[list[str], dict[str, str]]:
    """``torchrun --standalone --nproc_per_node 2 ARGS`` on the CPU and its environment."""
    command = [sys.executable, '-m', 'torch.distributed.run', '--standalone']
    command += ['--nproc_per_node', '2', *args]
    package = str(Path(riskaware_nav.__file__).parents[1])  # the one under test
    path = os.pathsep.join([package, os.environ.get('PYTHONPATH', '')])
    env = {**os.environ, 'PYTHONPATH': path, 'OMP_NUM_THREADS': '1', 'CUDA_VISIBLE_DEVICES': ''}
    return command, env


def _torchrun(*args: str) -> str:
    """Run ``torchrun --standalone --nproc_per_node 2 ARGS`` on the CPU; return its output."""
    command, env = _torchrun_command(*args)
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def _equal(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_two_ranks_train_one_model_with_identical_weights_and_one_checkpoint(data, tmp_path):
    out = tmp_path / 'model.pt'
    output = _torchrun(str(TOOL), str(data), str(out))
    ranks = [torch.load(tmp_path / f'rank{r}.pt', weights_only=True) for r in range(2)]
    assert _equal(ranks[0], ranks[1])
    loaded = load_checkpoint(out)
    assert loaded.meta.arch == 'bayesian_segnet' and loaded.meta.width == 1 / 32
    assert loaded.meta.training['processes'] == 2
    assert output.count('epoch 2/2:') == 1  # only rank 0 logs
    assert not (tmp_path / 'model.pt.resume').exists()
    initial = load_checkpoint(out).meta.build().state_dict()
    assert not _equal(ranks[0], initial)


def test_bootstrap_members_on_two_ranks_equal_the_members_trained_in_one_process(data, tmp_path):
    args = ['train', '--data', str(data), '--model', 'segnet', '--width', '0.03125']
    args += ['--input-size', '32x48', '--epochs', '1', '--batch-size', '2', '--bootstrap', '2']
    args += ['--device', 'cpu', '--quiet']
    output = _torchrun('-m', 'riskaware_nav', *args, '--out', str(tmp_path / 'ranks'))
    assert main([*args, '--out', str(tmp_path / 'one')]) == 0
    for k in range(2):
        assert f'bootstrap {k}, epoch 1/1:' in output
        spread = load_checkpoint(tmp_path / 'ranks' / f'bootstrap_{k}.pt')
        single = load_checkpoint(tmp_path / 'one' / f'bootstrap_{k}.pt')
        assert spread.meta.training['bootstrap_member'] == k
        assert _equal(spread.model.state_dict(), single.model.state_dict())
        assert spread.meta.metrics == single.meta.metrics
    members = [load_checkpoint(tmp_path / 'one' / f'bootstrap_{k}.pt') for k in range(2)]
    assert not _equal(members[0].model.state_dict(), members[1].model.state_dict())


def test_an_interrupted_two_rank_run_resumes_on_both_ranks_from_its_last_epoch(data, tmp_path):
    out = tmp_path / 'model.pt'
    state = tmp_path / 'model.pt.resume'
    args = ['-m', 'riskaware_nav', 'train', '--data', str(data), '--out', str(out)]
    args += ['--model', 'segnet', '--width', '0.03125', '--input-size', '32x48']
    args += ['--epochs', '40', '--batch-size', '2', '--lr', '0.01', '--device', 'cpu', '--quiet']
    command, env = _torchrun_command(*args)
    child = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        for _ in range(1200):
            if state.exists() or child.poll() is not None:
                break
            time.sleep(0.05)
        child.send_signal(signal.SIGINT)
        assert child.wait(timeout=60) != 0
    finally:
        child.kill()
        child.communicate()
    saved = torch.load(state, weights_only=True)
    done = saved['epoch']
    assert 1 <= done < 40
    tool = [str(TOOL), str(data), str(out), '--arch', 'segnet', '--epochs', str(done + 1)]
    output = _torchrun(*tool, '--resume')
    assert f'epoch {done + 1}/{done + 1}:' in output
    assert f'epoch {done}/' not in output  # both ranks went on from the saved epoch
    ranks = [torch.load(tmp_path / f'rank{r}.pt', weights_only=True) for r in range(2)]
    assert _equal(ranks[0], ranks[1])
    assert not _equal(ranks[0], saved['model'])
    assert load_checkpoint(out).meta.training['best_epoch'] <= done + 1
    assert not state.exists()
