"""The surprise-factor evaluation: pairs, cost maps, known answers, a bag, the report, the CLI."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from riskaware_nav.evaluation import (
    EvaluationConfig,
    EvaluationError,
    FrameSegmentation,
    MapAnswer,
    PathRecord,
    PathResult,
    PreparedFrame,
    Setting,
    draw_pairs,
    evaluate_bag,
    evaluate_paths,
    gt_cost_map,
    map_mismatch,
    prepare_frames,
    run_evaluation,
    settings,
    summarize,
)
from riskaware_nav.io.bags import IMAGE_TOPIC, LABEL_TOPIC, LabelledImage, write_bag
from riskaware_nav.perception.checkpoint import ModelMeta, save_checkpoint
from riskaware_nav.perception.loading import load_segmenter
from riskaware_nav.perception.sampler import Segmenter
from riskaware_nav.planning.planner import NoPathError, plan
from riskaware_nav.report import headline, title, write_report
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS
from test_bags import FIXTURES, raw_image, write_raw

REPO = Path(__file__).resolve().parents[1]
ROAD, VEGETATION, CAR, BACKGROUND = (
    AEROSCAPES_CLASSES.index(n) for n in ('Road', 'Vegetation', 'Car', 'Background')
)
GT_ONLY = (Setting('ground_truth', 0.0, 0, 0),)


def cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    code = 'import sys; from riskaware_nav.cli import main; sys.exit(main())'
    return subprocess.run(
        [sys.executable, '-c', code, *map(str, args)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )


def scene(seed: int, height: int = 24, width: int = 32) -> LabelledImage:
    """A small labelled scene: vegetation, a road, a car, some unlabelled pixels."""
    rng = np.random.default_rng(seed)
    labels = np.full((height, width), VEGETATION, np.uint8)
    labels[:, width // 3 : width // 3 + 4] = ROAD
    labels[height // 2 : height // 2 + 3, 5:12] = CAR
    labels[:2, :3] = 255
    image = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    return LabelledImage(image, labels)


# Building blocks


def test_gt_cost_map_costs_unlabelled_pixels_as_background_by_default() -> None:
    labels = np.array([[ROAD, 255], [CAR, VEGETATION]], np.uint8)
    np.testing.assert_array_equal(gt_cost_map(labels, DEFAULT_CLASS_COSTS), [[1, 20], [90, 5]])
    np.testing.assert_array_equal(
        gt_cost_map(labels, DEFAULT_CLASS_COSTS, 33.0), [[1, 33], [90, 5]]
    )
    assert gt_cost_map(labels, DEFAULT_CLASS_COSTS).dtype == np.float32


def test_gt_cost_map_rejects_labels_outside_the_classes() -> None:
    with pytest.raises(EvaluationError, match=r'values \[12, 200\] outside 0..11 and 255'):
        gt_cost_map(np.array([[12, 200, 255]]), DEFAULT_CLASS_COSTS)
    with pytest.raises(EvaluationError, match='H×W integer array'):
        gt_cost_map(np.zeros((2, 2, 3), np.uint8), DEFAULT_CLASS_COSTS)
    with pytest.raises(EvaluationError, match='unlabelled cost must be finite and positive'):
        gt_cost_map(np.zeros((2, 2), np.uint8), DEFAULT_CLASS_COSTS, 0.0)


def test_pairs_are_seeded_per_frame_and_lie_on_traversable_labelled_cells() -> None:
    labels = scene(0).labels
    kwargs = {'seed': 3, 'class_costs': DEFAULT_CLASS_COSTS, 'non_traversable': (CAR,)}
    pairs = draw_pairs(labels, 50, frame_index=4, **kwargs)
    assert pairs.shape == (50, 2, 2) and pairs.dtype == np.int64
    np.testing.assert_array_equal(pairs, draw_pairs(labels, 50, frame_index=4, **kwargs))
    assert not np.array_equal(pairs, draw_pairs(labels, 50, frame_index=5, **kwargs))
    cells = labels[pairs[..., 0], pairs[..., 1]]
    assert not np.isin(cells, [CAR, 255]).any()
    assert (pairs[:, 0] != pairs[:, 1]).any(axis=1).all()


def test_a_frame_without_two_traversable_cells_cannot_be_paired() -> None:
    labels = np.full((3, 3), 255, np.uint8)
    labels[1, 1] = ROAD
    with pytest.raises(EvaluationError, match='1 traversable labelled cells, 2 are needed'):
        draw_pairs(labels, 1, seed=0, frame_index=0, class_costs=DEFAULT_CLASS_COSTS)


def test_surprise_of_a_hand_made_frame_has_the_known_answer() -> None:
    # Ground truth: a car in the middle of a road. The prediction misses it (all road) but
    # is uncertain there, so the risk-aware planner goes round through the vegetation below.
    gt = np.array(
        [
            [VEGETATION] * 5,
            [ROAD, ROAD, CAR, ROAD, ROAD],
            [VEGETATION] * 5,
        ],
        np.uint8,
    )
    gt_cost = gt_cost_map(gt, DEFAULT_CLASS_COSTS)
    class_cost = np.array([[5] * 5, [1] * 5, [5] * 5], np.float32)  # predicted: road in row 1
    uncertainty = np.zeros((3, 5), np.float32)
    uncertainty[1, 2] = 2.0
    uncertainty[0, 1:4] = 3.0
    pairs = np.array([[[1, 0], [1, 4]]])

    def planner(cost: np.ndarray):
        return lambda start, goal: plan(cost, start, goal).path

    (neutral,) = evaluate_paths(pairs, planner(class_cost), class_cost, gt_cost)
    assert neutral.cells == 5  # straight through the car
    assert neutral.expected_cost == 5.0 and neutral.actual_cost == 94.0
    assert neutral.surprise == pytest.approx(89 / 94)
    risky = class_cost + 8.0 * uncertainty  # C = L + λ·V̂, λ = 8
    (aware,) = evaluate_paths(pairs, planner(risky), class_cost, gt_cost)
    np.testing.assert_array_equal(aware.path, [[1, 0], [1, 1], [2, 2], [1, 3], [1, 4]])
    assert aware.expected_cost == 9.0 and aware.actual_cost == 9.0  # L: 1+1+5+1+1
    assert aware.surprise == 0.0


def test_a_pair_without_a_path_is_recorded_as_failed() -> None:
    gt_cost = np.ones((2, 2), np.float32)

    def blocked(start: tuple[int, int], goal: tuple[int, int]) -> np.ndarray:
        raise NoPathError(f'no path from {start} to {goal}')

    (result,) = evaluate_paths(np.array([[[0, 0], [1, 1]]]), blocked, gt_cost, gt_cost)
    assert result.error == 'no path from (0, 0) to (1, 1)'
    assert math.isnan(result.surprise) and result.path is None


def _record(setting: Setting, frame: int, pair: int, expected: float, actual: float):
    surprise = abs(expected - actual) / actual
    result = PathResult(pair, (0, 0), (1, 1), expected, actual, surprise, 2, None, None)
    return PathRecord(setting, frame, 0, result)


def test_summary_is_a_mean_of_ratios_paired_with_the_baseline_and_the_optimum() -> None:
    base = Setting('deterministic', 0.0, 0, 0)
    ours = Setting('dropout', 8.0, 5, 0)
    best = Setting('ground_truth', 0.0, 0, 0)
    baseline = [_record(base, 0, 0, 1.0, 2.0), _record(base, 0, 1, 10.0, 100.0)]
    optimal = [_record(best, 0, 0, 1.0, 1.0), _record(best, 0, 1, 50.0, 50.0)]
    records = [_record(ours, 0, 0, 2.0, 2.0), _record(ours, 0, 1, 50.0, 100.0)]
    summary = summarize(ours, records, [12.0, 14.0, 40.0], baseline, optimal)
    assert summary.mean_surprise == pytest.approx((0.0 + 0.5) / 2)  # not |52 − 102| / 102
    assert summary.median_surprise == pytest.approx(0.25)
    assert summary.trimmed_surprise == pytest.approx(0.25)  # two paths: 10 % cuts none
    assert summary.mean_expected_cost == 26.0 and summary.mean_actual_cost == 51.0
    assert summary.actual_to_optimal == pytest.approx(51.0 / 25.5)
    assert summary.signed_error == pytest.approx(-25.0)
    assert (summary.overestimated, summary.underestimated) == (0.0, 0.5)
    assert summary.inference_ms == 14.0 and summary.samples == 5  # the median
    comparison = summary.vs_deterministic
    assert comparison is not None and comparison.pairs == 2
    assert comparison.surprise.mean == pytest.approx(((0 - 0.5) + (0.5 - 0.9)) / 2)
    assert comparison.actual_cost.mean == pytest.approx(0.0)
    assert comparison.win_rate == pytest.approx(0.5)  # one tie (2 = 2), one tie (100 = 100)
    low, high = summary.ci95
    assert low <= summary.mean_surprise <= high


def test_the_frame_bootstrap_is_wider_than_the_path_bootstrap_when_frames_differ() -> None:
    ours = Setting('dropout', 8.0, 5, 0)
    records = [
        _record(ours, frame, pair, 1.0 + frame + 0.01 * pair, 10.0)
        for frame in range(6)
        for pair in range(10)
    ]
    by_frame = summarize(ours, records, [])
    by_path = summarize(ours, records, [], ci_unit='path')
    assert by_frame.mean_surprise == by_path.mean_surprise
    width = by_frame.ci95[1] - by_frame.ci95[0]
    assert width > 2 * (by_path.ci95[1] - by_path.ci95[0])


def test_controls_and_the_one_pass_baseline_expand_from_the_risk_aware_settings() -> None:
    got = settings(
        ['deterministic', 'max_prob', 'dropout'],
        [8],
        [5],
        [3],
        controls=['placebo', 'oracle', 'kappa0'],
    )
    assert got == [
        Setting('deterministic', 0.0, 0, 0),
        Setting('max_prob', 8.0, 0, 0, 'max_prob'),
        Setting('dropout', 8.0, 5, 0),
        Setting('dropout', 0.0, 5, 0),
        Setting('placebo', 8.0, 5, 0, base='dropout'),
        Setting('oracle', 8.0, 5, 0, base='dropout'),
    ]
    assert got[4].request == got[2] and got[4].samples == 5
    assert got[1].segmentation_key == ('deterministic', 0, 0, 'max_prob', 0.0)
    with pytest.raises(EvaluationError, match=r"unknown controls \['sham'\]"):
        settings(['dropout'], [8], [5], [5], controls=['sham'])


def test_settings_expand_the_sweep_once_per_combination() -> None:
    got = settings(['ground_truth', 'deterministic', 'dropout', 'bootstrap'], [0, 8], [5], [3, 5])
    assert got == [
        Setting('ground_truth', 0.0, 0, 0),
        Setting('deterministic', 0.0, 0, 0),
        Setting('dropout', 0.0, 5, 0),
        Setting('dropout', 8.0, 5, 0),
        Setting('bootstrap', 0.0, 0, 3),
        Setting('bootstrap', 0.0, 0, 5),
        Setting('bootstrap', 8.0, 0, 3),
        Setting('bootstrap', 8.0, 0, 5),
    ]
    with pytest.raises(EvaluationError, match="unknown method 'magic'"):
        settings(['magic'], [8], [5], [5])
    with pytest.raises(EvaluationError, match='T values must be finite and ≥ 1'):
        settings(['dropout'], [8], [0], [5])


def test_risk_measures_keep_the_argmax_baseline_and_add_the_one_pass_risk_map() -> None:
    expected = settings(
        ['deterministic', 'dropout'],
        [1, 8],
        [5],
        [3],
        measure='expected_cost',
        controls=['placebo'],
    )
    assert expected == [
        Setting('deterministic', 0.0, 0, 0),  # the baseline: argmax labels, C = L
        Setting('deterministic', 0.0, 0, 0, 'expected_cost'),
        Setting('dropout', 0.0, 5, 0, 'expected_cost'),  # V̂ = 0: one λ, no controls
    ]
    assert [s.label() for s in expected] == [
        'deterministic',
        'deterministic λ=0 expected_cost',
        'dropout λ=0 T=5 expected_cost',
    ]
    tail = settings(
        ['deterministic', 'dropout'], [1], [5], [3], measure='cvar', controls=['placebo']
    )
    assert tail == [
        Setting('deterministic', 0.0, 0, 0),
        Setting('deterministic', 1.0, 0, 0, 'cvar', cvar_alpha=0.1),
        Setting('dropout', 1.0, 5, 0, 'cvar', cvar_alpha=0.1),
        Setting('placebo', 1.0, 5, 0, 'cvar', base='dropout', cvar_alpha=0.1),
    ]
    assert tail[2].label() == 'dropout λ=1 T=5 cvar α=0.1'
    with pytest.raises(EvaluationError, match=r'cvar_alpha must be in \(0, 1\]'):
        EvaluationConfig(settings=tuple(tail), cvar_alpha=0.0)
    with pytest.raises(EvaluationError, match=r'cvar_alpha must be in \(0, 1\], got 0'):
        EvaluationConfig(settings=(tail[1]._replace(cvar_alpha=0.0),))
    with pytest.raises(EvaluationError, match=r'cvar_alpha must be in \(0, 1\], got 2'):
        settings(['dropout'], [1], [5], [3], measure='cvar', cvar_alpha=2.0)
    other = tail[2]._replace(cvar_alpha=0.25)  # another α: its own segmentation and map
    assert other.segmentation_key != tail[2].segmentation_key
    assert tail[3].request == tail[2]


# A whole bag


def test_ground_truth_method_has_exactly_zero_surprise_and_every_frame_is_listed(
    tmp_path: Path,
) -> None:
    frames = [scene(k) for k in range(3)]
    image, labels = frames[0]
    img = 'sensor_msgs/msg/Image'
    bag = write_raw(
        tmp_path / 'bag',
        [
            *(
                message
                for k, (image, labels) in enumerate(frames)
                for message in (
                    (IMAGE_TOPIC, img, 10 + k, raw_image(10 + k, image, 'rgb8')),
                    (LABEL_TOPIC, img, 10 + k, raw_image(10 + k, labels, 'mono8')),
                )
            ),
            (IMAGE_TOPIC, img, 20, raw_image(20, image, 'rgb8')),  # no label
            (IMAGE_TOPIC, img, 21, raw_image(21, image, 'rgb8')),  # label of the wrong size
            (LABEL_TOPIC, img, 21, raw_image(21, labels[:-1], 'mono8')),
        ],
    )
    config = EvaluationConfig(settings=GT_ONLY, pairs=4, seed=1)
    evaluation = evaluate_bag(bag, None, config, progress=False)
    (summary,) = evaluation.summaries
    assert summary.mean_surprise == 0.0 and summary.paths == 12 and summary.failed_paths == 0
    assert all(r.result.surprise == 0.0 for r in evaluation.records)
    assert evaluation.frames.total == 5 and evaluation.frames.evaluated == 3
    assert [(s.index, s.stamp_ns, s.cause) for s in evaluation.frames.skipped] == [
        (3, 20, 'unusable_frame'),
        (4, 21, 'unusable_frame'),
    ]
    account, prepared = prepare_frames(bag, config)  # the node's way: the same frames and pairs
    assert account == evaluation.frames
    starts = {(r.frame_index, r.result.pair): r.result.start for r in evaluation.records}
    assert starts == {
        (f.index, k): (int(pair[0, 0]), int(pair[0, 1]))
        for f in prepared
        for k, pair in enumerate(f.pairs)
    }
    written = write_report(evaluation, tmp_path / 'report')
    report = json.loads((tmp_path / 'report' / 'report.json').read_text())
    assert report['frames'] == {
        'total': 5,
        'evaluated': 3,
        'skipped': [
            {'index': 3, 'stamp': 20, 'reason': f'no label on {LABEL_TOPIC} with this stamp'},
            {'index': 4, 'stamp': 21, 'reason': 'label is 23×32, image is 24×32'},
        ],
    }
    (result,) = report['results']
    assert result['method'] == 'ground_truth' and result['mean_surprise'] == 0.0
    assert set(result) >= {
        'method',
        'risk_weight',
        'samples',
        'mean_expected_cost',
        'mean_actual_cost',
        'mean_surprise',
        'ci95',
        'paths',
        'failed_paths',
        'inference_ms',
    }
    assert report['settings']['unlabelled_cost'] == 20.0
    with (tmp_path / 'report' / 'paths.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 12 and {r['surprise'] for r in rows} == {'0.0'}
    markdown = (tmp_path / 'report' / 'report.md').read_text()
    assert 'Unlabelled ground-truth pixels (255) count at cost 20' in markdown
    assert 'label is 23×32, image is 24×32' in markdown
    assert tmp_path / 'report' / 'qualitative.png' in written


def test_evaluate_cli_writes_the_report(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, [scene(k) for k in range(2)], storage='mcap')
    out = tmp_path / 'out'
    result = cli('evaluate', bag, '--methods', 'ground_truth', '--pairs', '3', '--out', out)
    assert result.returncode == 0, result.stderr
    assert 'Surprise factor (mean) | 0.000' in result.stdout
    assert {p.name for p in out.iterdir()} >= {'report.json', 'report.md', 'paths.csv'}


@pytest.mark.parametrize('fixture', FIXTURES, ids=lambda p: p.name)
def test_evaluate_cli_on_a_bag_without_images_is_one_line_and_exit_status_2(
    tmp_path: Path, fixture: Path
) -> None:
    result = cli('evaluate', fixture, '--out', tmp_path / 'out')
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert result.stderr.count('\n') == 1
    assert f'lacks {IMAGE_TOPIC} and {LABEL_TOPIC}; its topics: ' in result.stderr
    assert not (tmp_path / 'out').exists()


def test_evaluate_cli_on_a_missing_or_truncated_bag_is_one_line_and_exit_status_2(
    tmp_path: Path,
) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, [scene(0)])
    db = bag / 'bag.db3'
    db.write_bytes(db.read_bytes()[:1000])
    for path, message in ((tmp_path / 'none', 'does not exist'), (bag, 'corrupt or truncated')):
        result = cli('evaluate', path, '--methods', 'ground_truth', '--out', tmp_path / 'out')
        assert result.returncode == 2
        assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr
        assert message in result.stderr


# With a (tiny, random) model


@pytest.fixture(scope='module')
def checkpoints(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """A tiny Bayesian SegNet and two bootstrap SegNets, randomly initialised."""
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp('models')
    paths = []
    for name, arch in (('dropout', 'bayesian_segnet'), ('b0', 'segnet'), ('b1', 'segnet')):
        meta = ModelMeta(arch=arch, width=1 / 16, input_size=(32, 32))
        path = folder / f'{name}.pt'
        save_checkpoint(path, meta.build(), meta)
        paths.append(path)
    return paths


@pytest.fixture
def two_scenes(tmp_path: Path, checkpoints: list[Path]) -> tuple[Path, Segmenter]:
    """A bag of two scenes and the tiny checkpoints' segmenter (torch on one thread)."""
    torch.set_num_threads(1)
    bag = tmp_path / 'bag'
    write_bag(bag, [scene(k) for k in range(2)])
    return bag, load_segmenter(checkpoints, 'cpu')


def test_every_method_is_evaluated_on_the_same_pairs_with_one_segmentation_per_lambda_sweep(
    tmp_path: Path, two_scenes: tuple[Path, Segmenter]
) -> None:
    bag, segmenter = two_scenes
    sweep = settings(
        ['ground_truth', 'deterministic', 'dropout', 'bootstrap', 'combined'], [0, 8], [2], [2]
    )
    config = EvaluationConfig(settings=tuple(sweep), pairs=3, seed=5)
    evaluation = evaluate_bag(bag, segmenter, config, progress=False)
    assert evaluation.frames.evaluated == 2
    by_setting = {s.setting: s for s in evaluation.summaries}
    assert len(by_setting) == 8
    assert all(s.paths == 6 for s in evaluation.summaries)
    for method in ('dropout', 'bootstrap', 'combined'):
        zero = next(s for s in evaluation.summaries if s.method == method and s.risk_weight == 0)
        eight = next(s for s in evaluation.summaries if s.method == method and s.risk_weight == 8)
        assert zero.inference_ms == eight.inference_ms > 0  # the same segmentation, reused
        assert eight.vs_deterministic is not None
    assert by_setting[Setting('ground_truth', 0.0, 0, 0)].mean_surprise == 0.0
    starts = {
        (r.setting, r.frame_index, r.result.pair): r.result.start for r in evaluation.records
    }
    for (_, frame, pair), start in starts.items():
        assert start == starts[(Setting('ground_truth', 0.0, 0, 0), frame, pair)]
    again = evaluate_bag(bag, segmenter, config, progress=False)
    assert [s.mean_surprise for s in again.summaries] == [
        s.mean_surprise for s in evaluation.summaries
    ]
    written = {p.name for p in write_report(evaluation, tmp_path / 'report')}
    assert {'surprise_vs_risk_weight.png', 'qualitative.png', 'report.md'} <= written


def test_the_risk_measures_are_evaluated_and_the_temperatures_reported(
    two_scenes: tuple[Path, Segmenter],
) -> None:
    bag, segmenter = two_scenes
    for measure, weight in (('expected_cost', 0.0), ('cvar', 1.0)):
        sweep = settings(
            ['deterministic', 'dropout'], [weight], [2], [2], measure=measure, cvar_alpha=0.2
        )
        config = EvaluationConfig(settings=tuple(sweep), pairs=2, seed=5)
        evaluation = evaluate_bag(bag, segmenter, config, progress=False)
        assert [s.setting for s in evaluation.summaries] == sweep
        assert all(s.paths == 4 for s in evaluation.summaries)
        assert evaluation.summaries[2].vs_deterministic is not None
        assert evaluation.models['temperature'] == '1, 1, 1'  # uncalibrated checkpoints
        shown = headline(evaluation)  # Table I's columns: the argmax baseline, then dropout
        assert [s.setting for s in shown] == [sweep[0], sweep[2]]
        alpha = ' α=0.2' if measure == 'cvar' else ''
        assert title(evaluation.summaries[1]) == f'Deterministic (λ={weight:g} {measure}{alpha})'


def test_cvar_settings_of_another_alpha_get_their_own_maps(
    two_scenes: tuple[Path, Segmenter],
) -> None:
    bag, segmenter = two_scenes
    tails = [Setting('dropout', 4.0, 2, 0, 'cvar', cvar_alpha=a) for a in (0.05, 1.0)]
    both = EvaluationConfig(settings=(Setting('deterministic', 0.0, 0, 0), *tails), pairs=6)
    together = evaluate_bag(bag, segmenter, both, progress=False)
    for tail in tails:  # each α alone gives the paths it gave beside the other
        alone = EvaluationConfig(settings=(Setting('deterministic', 0.0, 0, 0), tail), pairs=6)
        single = evaluate_bag(bag, segmenter, alone, progress=False)
        ours = [r.result for r in together.records if r.setting == tail]
        assert ours == [r.result for r in single.records if r.setting == tail]
    tight, flat = ([r.result for r in together.records if r.setting == t] for t in tails)
    assert tight != flat  # α = 1: CVaR = E, no tail penalty


def test_evaluate_cli_with_checkpoints_prints_table_one(
    tmp_path: Path, checkpoints: list[Path]
) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, [scene(0)])
    result = cli(
        'evaluate',
        bag,
        '--out',
        tmp_path / 'out',
        '--pairs',
        '2',
        '--samples',
        '2',
        '--bootstraps',
        '2',
        '--device',
        'cpu',
        '--checkpoints',
        *checkpoints,
    )
    assert result.returncode == 0, result.stderr
    assert (
        '| Measure | Ground Truth | Deterministic | Dropout (λ=8 T=2) | Bootstraps (λ=8 K=2) |'
        in result.stdout
    )
    report = json.loads((tmp_path / 'out' / 'report.json').read_text())
    assert [r['method'] for r in report['results']] == [
        'ground_truth',
        'deterministic',
        'dropout',
        'bootstrap',
    ]


def test_bad_evaluation_options_are_one_line_and_exit_status_2(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, [scene(0)])
    for options, message in (
        (('--pairs', '0'), '--pairs must be an integer in [1, 1000], got 0'),
        (('--non-traversable', 'Lava'), "--non-traversable must be a list, each one of ''"),
        (('--samples', '0'), '--samples must be a list, each an integer in [1, 100], got [0]'),
        (('--samples', '0', '--methods', 'ground_truth'), '--samples must be a list'),
        (('--measure', 'bogus'), '--measure must be one of cost_std'),
        (('--class-costs', '1', '2'), '--class-costs must be 12 values'),
        (('--unlabelled-cost', '0'), '--unlabelled-cost: must be < 0 (the cost of Background)'),
    ):
        result = cli('evaluate', bag, '--out', tmp_path / 'out', *options)
        assert result.returncode == 2, result.stderr
        assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr
        assert message in result.stderr


def test_the_evaluate_options_are_the_evaluators_parameters() -> None:
    import argparse

    from riskaware_nav.cli.evaluate import config_of, configure_parser

    parser = argparse.ArgumentParser()
    configure_parser(parser)
    defaults = parser.parse_args(['bag', '--out', 'out'])
    assert config_of(defaults) == EvaluationConfig(
        tuple(settings(['ground_truth', 'deterministic', 'dropout', 'bootstrap'], [8], [5], [5]))
    )
    args = parser.parse_args(
        ['bag', '--out', 'out', '--non-traversable', 'car', '9', '--unlabelled-cost', '3']
    )
    config = config_of(args)
    assert config.non_traversable == (CAR, VEGETATION) and config.unlabelled_cost == 3.0


# The loop with an injected map source and planner


class _HandMadeSource:
    """Frame k's segmentation: the ground truth's labels, V̂ = k + 1 everywhere."""

    def __init__(self) -> None:
        self.requests: list[tuple[int, Setting]] = []
        self.ground_truth_frames: list[int] = []

    def segment(self, frame: PreparedFrame, request: Setting) -> MapAnswer | str:
        self.requests.append((frame.index, request))
        if frame.index == 2:
            return 'no answer for frame 2'
        labels = np.where(frame.labels == 255, VEGETATION, frame.labels).astype(np.uint8)
        class_cost = DEFAULT_CLASS_COSTS[labels].astype(np.float32)
        uncertainty = np.full(labels.shape, frame.index + 1.0, np.float32)
        seg = FrameSegmentation(labels, class_cost, uncertainty, uncertainty, 1.0)
        return MapAnswer(seg, self._own_plan)

    @staticmethod
    def _own_plan(start: tuple[int, int], goal: tuple[int, int]) -> np.ndarray:
        return np.array([start, goal])  # the "graph's" planner: a straight hop

    def ground_truth(self, frame: PreparedFrame, cost: np.ndarray) -> None:
        self.ground_truth_frames.append(frame.index)


def test_the_loop_plans_controls_on_their_own_uncertainty_with_the_injected_planner(
    tmp_path: Path,
) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, [scene(k) for k in range(3)])
    sweep = settings(
        ['ground_truth', 'dropout'], [2.0], [2], [1], controls=['placebo', 'constant', 'oracle']
    )
    config = EvaluationConfig(settings=tuple(sweep), pairs=2)
    account, frames = prepare_frames(bag, config)
    planned: list[np.ndarray] = []

    def planner(cost: np.ndarray):
        planned.append(cost)
        return lambda start, goal: plan(cost, start, goal).path

    source = _HandMadeSource()
    evaluation = run_evaluation(bag, account, frames, config, source, planner)
    assert source.ground_truth_frames == [0, 1, 2]
    assert [i for i, _ in source.requests] == [0, 1, 2]  # one request: dropout λ=2 T=2
    assert [(s.cause, s.reason) for s in evaluation.frames.skipped] == [
        ('no_map', 'no answer for frame 2')
    ]
    assert evaluation.frames.evaluated == 2
    assert {r.frame_index for r in evaluation.records} == {0, 1}
    # ground truth: 3 frames; placebo, constant, oracle: 2 frames each (dropout: its own plan)
    assert len(planned) == 3 + 3 * 2
    gt0, (placebo0, placebo1), (constant0, _), (oracle0, _) = (
        planned[0],
        planned[3:5],
        planned[5:7],
        planned[7:9],
    )
    l0 = frames[0].gt_cost  # predicted = ground truth except the unlabelled corner
    known = frames[0].labels != 255
    np.testing.assert_allclose(placebo0[known], l0[known] + 2.0 * 2)  # V̂ of frame 1
    np.testing.assert_allclose(placebo1[known], frames[1].gt_cost[known] + 2.0 * 1)  # frame 0
    np.testing.assert_allclose(constant0[known], l0[known] + 2.0 * 1)
    np.testing.assert_allclose(oracle0[known], l0[known])  # |L − L_gt| = 0 where labelled
    np.testing.assert_allclose(gt0, frames[0].gt_cost)
    own = [r for r in evaluation.records if r.setting.method == 'dropout']
    assert all(r.result.cells == 2 for r in own)  # planned by the source's own planner


def test_a_map_made_with_other_settings_is_named_for_what_differs() -> None:
    request = Setting('combined', 8.0, 5, 3)
    config = EvaluationConfig(settings=(request,), non_traversable=(CAR,))
    good = {
        'method': 'combined',
        'measure': 'cost_std',
        'num_samples': 8,
        'risk_weight': 8.0,
        'class_costs': config.planned_class_costs.tolist(),
    }
    assert math.isinf(good['class_costs'][CAR])
    assert map_mismatch(request, config, **good) is None
    assert map_mismatch(request, config, **{**good, 'num_samples': 10}) == 'T/K 10 (wanted 8)'
    bad = {**good, 'method': 'dropout', 'measure': 'entropy', 'risk_weight': 4.0}
    assert map_mismatch(request, config, **bad) == (
        "method 'dropout' (wanted 'combined'); measure 'entropy' (wanted 'cost_std'); "
        'λ 4 (wanted 8)'
    )
    costs = list(DEFAULT_CLASS_COSTS)  # Car traversable: the node was not told
    assert 'class costs' in str(map_mismatch(request, config, **{**good, 'class_costs': costs}))
    max_prob = Setting('max_prob', 8.0, 0, 0, 'max_prob')
    one_pass = {**good, 'method': 'deterministic', 'measure': 'max_prob', 'num_samples': 1}
    assert (
        map_mismatch(
            max_prob,
            EvaluationConfig(settings=(max_prob,)),
            **{
                **one_pass,
                'class_costs': list(DEFAULT_CLASS_COSTS),
            },
        )
        is None
    )
    cvar = Setting('dropout', 1.0, 5, 0, 'cvar', cvar_alpha=0.25)
    cvar_map = {
        **good,
        'method': 'dropout',
        'measure': 'cvar',
        'num_samples': 5,
        'risk_weight': 1.0,
    }
    cvar_config = EvaluationConfig(settings=(cvar,), non_traversable=(CAR,))
    assert map_mismatch(cvar, cvar_config, **cvar_map, cvar_alpha=0.25) is None
    assert map_mismatch(cvar, cvar_config, **cvar_map, cvar_alpha=0.1) == (
        'cvar_alpha 0.1 (wanted 0.25)'
    )
