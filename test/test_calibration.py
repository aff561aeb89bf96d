"""Temperature scaling: the fit, the ECE it is judged by, the segmenter, the calibrate command."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from riskaware_nav.cli import main
from riskaware_nav.evaluation import Calibration
from riskaware_nav.perception import (
    CalibrationError,
    LoadedModel,
    ModelMeta,
    Segmenter,
    bayesian_segnet,
    fit_temperature,
    load_checkpoint,
    save_checkpoint,
    segnet,
)
from riskaware_nav.perception.calibration import temperature_nll
from riskaware_nav.perception.checkpoint import preprocess
from riskaware_nav.synthesis.synth import write_dataset
from riskaware_nav.training import calibrate_checkpoint

SIZE = (48, 64)
TINY = 1 / 16

pytestmark = pytest.mark.usefixtures('one_torch_thread', 'torch_seed')


def test_ece_of_a_toy_case_by_hand() -> None:
    # 15 bins: 0.9 falls in bin 13 (half right: gap 0.4), 0.6 in bin 8 (all right: gap 0.4)
    calibration = Calibration(15)
    calibration.add([0.9, 0.9, 0.6, 0.6], [True, False, True, True])
    assert calibration.ece == pytest.approx((2 * 0.4 + 2 * 0.4) / 4)


@pytest.mark.parametrize('temperature', [0.5, 1.0, 2.5])
def test_fitted_temperature_recovers_the_one_labels_were_drawn_with(temperature: float) -> None:
    generator = torch.Generator().manual_seed(1)
    logits = 3 * torch.randn(40000, 6, generator=generator)
    labels = torch.multinomial((logits / temperature).softmax(dim=1), 1, generator=generator)
    fitted = fit_temperature(logits, labels[:, 0])
    assert fitted == pytest.approx(temperature, rel=0.05)
    nll = temperature_nll(logits, labels[:, 0], fitted)
    assert nll <= min(
        temperature_nll(logits, labels[:, 0], t) for t in (0.8 * fitted, 1.25 * fitted)
    )


def test_temperature_scaling_lowers_the_ece_of_overconfident_logits() -> None:
    generator = torch.Generator().manual_seed(2)
    logits = 4 * torch.randn(20000, 5, generator=generator)
    labels = torch.multinomial((logits / 3).softmax(dim=1), 1, generator=generator)[:, 0]

    def ece(t: float) -> float:
        confidence, predicted = (logits / t).softmax(dim=1).max(dim=1)
        calibration = Calibration(15)
        calibration.add(confidence.numpy(), (predicted == labels).numpy())
        return calibration.ece

    assert ece(fit_temperature(logits, labels)) < 0.02 < ece(1.0)


@pytest.mark.parametrize(
    ('logits', 'labels', 'match'),
    [
        (torch.zeros(0, 3), torch.zeros(0, dtype=torch.long), 'no labelled pixels'),
        (torch.tensor([[0.0, math.nan]]), torch.tensor([0]), 'NaN or infinite'),
        (torch.tensor([[0.0, math.inf]]), torch.tensor([0]), 'NaN or infinite'),
        (torch.zeros(2, 3), torch.tensor([0, 3]), r'class indices 0\.\.2'),
        (torch.zeros(2, 3), torch.tensor([0]), 'N×C logits and N labels'),
    ],
)
def test_unusable_logits_are_refused(
    logits: torch.Tensor, labels: torch.Tensor, match: str
) -> None:
    with pytest.raises(CalibrationError, match=match):
        fit_temperature(logits, labels)


def test_the_segmenter_divides_the_logits_by_each_models_temperature() -> None:
    model = segnet(width=TINY)
    meta = ModelMeta(arch='segnet', width=TINY, input_size=SIZE, temperature=2.0)
    image = np.random.default_rng(0).integers(0, 256, (*SIZE, 3), dtype=np.uint8)
    loaded = LoadedModel(model.eval(), meta)
    calibrated = Segmenter(None, [loaded], device='cpu').segment(
        image, method='bootstrap', num_bootstraps=1
    )
    raw = Segmenter(None, [loaded], device='cpu', calibrated=False).segment(
        image, method='bootstrap', num_bootstraps=1
    )
    with torch.inference_mode():
        z = model(preprocess(image, meta))[0]
    for seg, t in ((calibrated, 2.0), (raw, 1.0)):
        expected = (z / t).softmax(dim=0).amax(dim=0).numpy()
        np.testing.assert_allclose(seg.confidence, expected, atol=1e-5)
    np.testing.assert_array_equal(calibrated.labels, raw.labels)  # T keeps the argmax


@pytest.fixture(scope='module')
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp('synth')
    write_dataset(root, 4, seed=0, size=SIZE, val_fraction=0.5)
    return root


def test_calibrating_a_checkpoint_stores_its_temperature_and_figures(
    data: Path, tmp_path: Path
) -> None:
    meta = ModelMeta(arch='bayesian_segnet', width=TINY, input_size=SIZE, metrics={'x': 1})
    model = bayesian_segnet(width=TINY)
    save_checkpoint(tmp_path / 'm.pt', model, meta)
    result = calibrate_checkpoint(
        tmp_path / 'm.pt', data, ['000002', '000003'], pixels_per_image=500
    )
    assert 0.05 < result.temperature < 20
    assert result.pixels == 1000
    assert result.nll_after <= result.nll_before
    stored = load_checkpoint(tmp_path / 'm.pt').meta
    assert stored.temperature == result.temperature
    assert stored.metrics['x'] == 1
    assert stored.metrics['calibration']['frames'] == 2
    assert stored == dataclasses.replace(
        meta, temperature=stored.temperature, metrics=stored.metrics
    )


def test_the_calibrate_command_fits_every_checkpoint_and_reports_every_method(
    data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = [tmp_path / 'dropout.pt', *(tmp_path / f'b{k}.pt' for k in range(5))]
    save_checkpoint(
        paths[0],
        bayesian_segnet(width=TINY),
        ModelMeta(arch='bayesian_segnet', width=TINY, input_size=SIZE),
    )
    for path in paths[1:]:
        save_checkpoint(
            path, segnet(width=TINY), ModelMeta(arch='segnet', width=TINY, input_size=SIZE)
        )
    argv = ['calibrate', '--data', str(data), '--checkpoints', *map(str, paths), '--pixels', '300']
    assert main([*argv, '--out', str(tmp_path / 'out'), '--device', 'cpu']) == 0
    printed = capsys.readouterr().out
    assert all(f'{p.name}: temperature' in printed for p in paths)
    table = json.loads((tmp_path / 'out' / 'calibration.json').read_text())
    assert set(table) == {'deterministic', 'dropout T=5', 'bootstrap K=5'}
    assert (tmp_path / 'out' / 'reliability_before.png').is_file()
    assert (tmp_path / 'out' / 'reliability_after.png').is_file()
    temperatures = [load_checkpoint(p).meta.temperature for p in paths]
    assert all(t != 1.0 for t in temperatures)
    assert main([*argv, '--pixels', '0']) == 2
