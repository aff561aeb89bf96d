from __future__ import annotations

import cv2
import numpy as np
import pytest

from riskaware_nav.cli import main
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, IGNORE_LABEL, KENTLAND_CLASSES
from riskaware_nav.synthesis.synth import SynthError, render_scene, write_dataset

SMALL = (90, 120)


def test_a_scene_is_an_rgb_image_with_a_class_label_of_the_same_size():
    scene = render_scene(0, 0, 'aeroscapes', SMALL)
    assert scene.image.shape == (*SMALL, 3) and scene.image.dtype == np.uint8
    assert scene.label.shape == SMALL and scene.label.dtype == np.uint8
    assert scene.label.max() < len(AEROSCAPES_CLASSES)
    assert scene.image.std() > 10  # textured, not a flat fill


@pytest.mark.parametrize('domain', ['aeroscapes', 'shifted'])
def test_scenes_are_deterministic_for_seed_and_index(domain):
    first, again = render_scene(7, 3, domain, SMALL), render_scene(7, 3, domain, SMALL)
    assert np.array_equal(first.image, again.image)
    assert np.array_equal(first.label, again.label)
    assert not np.array_equal(first.image, render_scene(8, 3, domain, SMALL).image)
    assert not np.array_equal(first.image, render_scene(7, 4, domain, SMALL).image)


def test_the_aeroscapes_domain_covers_all_twelve_classes_dominated_by_the_common_ones():
    counts = np.zeros(256, np.int64)
    for index in range(19):
        counts += np.bincount(
            render_scene(0, index, 'aeroscapes', SMALL).label.ravel(), minlength=256
        )
    assert (counts[: len(AEROSCAPES_CLASSES)] > 0).all()
    share = counts / counts.sum()
    names = list(AEROSCAPES_CLASSES)
    common = share[[names.index('Background'), names.index('Vegetation'), names.index('Road')]]
    assert common.sum() > 0.75
    rare = [names.index(n) for n in ('Person', 'Bike', 'Drone', 'Boat', 'Animal')]
    assert (share[rare] < 0.02).all()


def test_the_shifted_domain_labels_only_the_four_kentland_classes():
    values = set()
    for index in range(6):
        values |= set(np.unique(render_scene(0, index, 'shifted', SMALL).label).tolist())
    assert values == {*KENTLAND_CLASSES, IGNORE_LABEL}


def test_the_shifted_domain_looks_different():
    def mean_colour(domain):
        return np.mean(
            [render_scene(0, i, domain, SMALL).image.mean(axis=(0, 1)) for i in range(6)], axis=0
        )

    aero, shifted = mean_colour('aeroscapes'), mean_colour('shifted')
    assert shifted[0] - shifted[2] > aero[0] - aero[2] + 10  # warmer light, browner palette


def test_write_dataset_writes_the_aeroscapes_layout(tmp_path):
    summary = write_dataset(tmp_path, 5, seed=1, size=SMALL, val_fraction=0.4)
    assert summary.train_ids == ('000000', '000001', '000002')
    assert summary.val_ids == ('000003', '000004')
    assert (tmp_path / 'ImageSets' / 'trn.txt').read_text().split() == list(summary.train_ids)
    assert (tmp_path / 'ImageSets' / 'val.txt').read_text().split() == list(summary.val_ids)
    image = cv2.imread(str(tmp_path / 'JPEGImages' / '000004.jpg'), cv2.IMREAD_COLOR)
    label = cv2.imread(str(tmp_path / 'SegmentationClass' / '000004.png'), cv2.IMREAD_UNCHANGED)
    assert image.shape == (*SMALL, 3) and label.shape == SMALL
    assert np.array_equal(label, render_scene(1, 4, 'aeroscapes', SMALL).label)
    assert sum(summary.class_frequency) == pytest.approx(1.0)


def test_an_image_does_not_depend_on_the_count_or_the_first_index(tmp_path):
    write_dataset(tmp_path / 'a', 2, seed=4, size=SMALL)
    write_dataset(tmp_path / 'b', 4, seed=4, size=SMALL)
    summary = write_dataset(tmp_path / 'c', 2, seed=4, size=SMALL, val_fraction=0, first=1)
    assert summary.train_ids == ('000001', '000002')
    image = (tmp_path / 'b' / 'JPEGImages' / '000001.jpg').read_bytes()
    assert (tmp_path / 'a' / 'JPEGImages' / '000001.jpg').read_bytes() == image
    assert (tmp_path / 'c' / 'JPEGImages' / '000001.jpg').read_bytes() == image


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'domain': 'kentland'}, 'unknown domain'),
        ({'size': (16, 120)}, 'too small'),
        ({'count': 0}, 'count must be at least 1'),
        ({'first': -1}, 'first at least 0'),
        ({'val_fraction': 1.0}, 'val fraction'),
    ],
)
def test_bad_arguments_are_rejected(tmp_path, kwargs, match):
    args = {'count': 1, 'size': SMALL, **kwargs}
    with pytest.raises(SynthError, match=match):
        write_dataset(tmp_path, **args)


def test_the_cli_writes_a_dataset_and_reports_bad_arguments(tmp_path, capsys):
    assert (
        main(
            [
                'synth',
                '--out',
                str(tmp_path),
                '--count',
                '2',
                '--size',
                '64x96',
                '--domain',
                'shifted',
            ]
        )
        == 0
    )
    assert 'wrote 2 trn + 0 val images' in capsys.readouterr().out
    assert len(list((tmp_path / 'SegmentationClass').iterdir())) == 2
    assert main(['synth', '--out', str(tmp_path), '--count', '0']) == 2
    assert 'count must be at least 1' in capsys.readouterr().err
