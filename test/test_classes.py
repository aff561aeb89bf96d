from __future__ import annotations

import numpy as np
import pytest

from riskaware_nav.semantics.classes import (
    AEROSCAPES_CLASSES,
    DEFAULT_CLASS_COSTS,
    IGNORE_LABEL,
    KENTLAND_CLASSES,
    NUM_CLASSES,
    PALETTE,
    colorize,
)


def test_classes_follow_aeroscapes_index_order_with_the_papers_costs():
    assert NUM_CLASSES == len(AEROSCAPES_CLASSES) == 12
    assert AEROSCAPES_CLASSES[0] == 'Background'
    assert AEROSCAPES_CLASSES[10] == 'Road'
    assert AEROSCAPES_CLASSES[11] == 'Sky'
    assert DEFAULT_CLASS_COSTS.dtype == np.float32
    costs = dict(zip(AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS.tolist(), strict=True))
    assert costs['Road'] == 1
    assert costs['Vegetation'] == 5
    assert costs['Person'] == 140
    assert costs['Sky'] == 150


def test_constants_are_read_only():
    with pytest.raises(ValueError, match='read-only'):
        DEFAULT_CLASS_COSTS[0] = 0
    with pytest.raises(ValueError, match='read-only'):
        PALETTE[0, 0] = 1


def test_palette_is_the_pascal_voc_colour_map():
    def voc_colour(index: int) -> list[int]:
        rgb = [0, 0, 0]
        for bit in range(8):
            for channel in range(3):
                rgb[channel] |= ((index >> (3 * bit + channel)) & 1) << (7 - bit)
        return rgb

    assert PALETTE.shape == (12, 3)
    assert PALETTE.dtype == np.uint8
    assert PALETTE.tolist() == [voc_colour(i) for i in range(12)]


def test_kentland_classes_are_road_vegetation_construction_car():
    assert [AEROSCAPES_CLASSES[i] for i in KENTLAND_CLASSES] == [
        'Road',
        'Vegetation',
        'Construction',
        'Car',
    ]


def test_colorize_maps_labels_to_palette_and_ignore_to_white():
    labels = np.array([[0, 10], [IGNORE_LABEL, 11]], dtype=np.uint8)
    rgb = colorize(labels)
    assert rgb.shape == (2, 2, 3)
    assert rgb[0, 1].tolist() == PALETTE[10].tolist()
    assert rgb[1, 0].tolist() == [255, 255, 255]


@pytest.mark.parametrize('bad', [np.array([[12]]), np.array([[-1]]), np.zeros(3, dtype=np.uint8)])
def test_colorize_rejects_unknown_labels_and_wrong_rank(bad):
    with pytest.raises(ValueError, match='labels'):
        colorize(bad)
