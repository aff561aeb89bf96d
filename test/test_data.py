from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from riskaware_nav.perception.checkpoint import ModelMeta
from riskaware_nav.semantics.classes import IGNORE_LABEL
from riskaware_nav.training.dataset import (
    AeroscapesDataset,
    DatasetError,
    dataset_split,
    load_sample,
    read_ids,
)

FIXTURES = Path(__file__).resolve().parent / 'fixtures' / 'aeroscapes'
META = ModelMeta(arch='segnet', width=1 / 16, input_size=(32, 48))


def _write(root: Path, name: str, image: np.ndarray, label: np.ndarray) -> None:
    cv2.imwrite(str(root / 'JPEGImages' / f'{name}.jpg'), image)
    cv2.imwrite(str(root / 'SegmentationClass' / f'{name}.png'), label)


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """A tiny Aeroscapes-layout folder: three 64×96 frames, two in trn and one in val."""
    for folder in ('JPEGImages', 'SegmentationClass', 'ImageSets'):
        (tmp_path / folder).mkdir()
    rng = np.random.default_rng(0)
    for k, name in enumerate(('a', 'b', 'c')):
        image = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
        label = np.full((64, 96), k, np.uint8)
        label[:, :48] = 10
        label[:8] = IGNORE_LABEL
        _write(tmp_path, name, image, label)
    (tmp_path / 'ImageSets' / 'trn.txt').write_text('a\nb\n')
    (tmp_path / 'ImageSets' / 'val.txt').write_text('c\n\n')
    return tmp_path


def test_the_dataset_split_is_read_from_the_split_files(root):
    assert dataset_split(root) == (('a', 'b'), ('c',), ())
    assert read_ids(root, 'val') == ('c',)


def test_the_paper_split_of_the_real_aeroscapes_ids_is_1963_653_653(tmp_path):
    for folder in ('JPEGImages', 'SegmentationClass', 'ImageSets'):
        (tmp_path / folder).mkdir()
    for name in ('trn', 'val'):
        shutil.copy(FIXTURES / f'{name}.txt', tmp_path / 'ImageSets' / f'{name}.txt')
    split = dataset_split(tmp_path, 'paper', seed=0)
    assert tuple(map(len, split)) == (1963, 653, 653)
    assert len(set(split.train) | set(split.val) | set(split.test)) == 3269
    assert dataset_split(tmp_path, 'paper', seed=0) == split
    assert dataset_split(tmp_path, 'paper', seed=1).train != split.train


def test_a_sample_is_rgb_resized_bilinear_with_its_label_resized_nearest(root):
    full = load_sample(root, 'b')
    assert full.image.shape == (64, 96, 3) and full.label.shape == (64, 96)
    bgr = cv2.imread(str(root / 'JPEGImages' / 'b.jpg'))
    assert np.array_equal(full.image, bgr[..., ::-1])
    small = load_sample(root, 'b', (32, 48))
    assert small.image.shape == (32, 48, 3) and small.label.shape == (32, 48)
    assert set(np.unique(small.label)) == {1, 10, IGNORE_LABEL}  # no blended label values


def test_a_missing_folder_is_an_error(root):
    shutil.rmtree(root / 'SegmentationClass')
    with pytest.raises(DatasetError, match='no SegmentationClass/ folder'):
        dataset_split(root)


def test_a_missing_split_file_is_an_error(root):
    (root / 'ImageSets' / 'val.txt').unlink()
    with pytest.raises(DatasetError, match=r'no split file ImageSets/val\.txt'):
        dataset_split(root)


def test_an_id_without_its_label_is_an_error(root):
    (root / 'SegmentationClass' / 'b.png').unlink()
    with pytest.raises(DatasetError, match="id 'b' has no label"):
        AeroscapesDataset(root, ['a', 'b'], META)


def test_an_id_without_its_image_is_an_error(root):
    (root / 'JPEGImages' / 'a.jpg').unlink()
    with pytest.raises(DatasetError, match=r"id 'a': missing or unreadable JPEGImages/a\.jpg"):
        load_sample(root, 'a')


@pytest.mark.parametrize('value', [12, 254])
def test_a_label_value_that_is_no_class_is_an_error(root, value):
    label = np.zeros((64, 96), np.uint8)
    label[5, 7] = value
    _write(root, 'a', np.zeros((64, 96, 3), np.uint8), label)
    with pytest.raises(DatasetError, match=f'label value {value} is not a class index'):
        load_sample(root, 'a')


def test_an_image_and_label_of_different_sizes_is_an_error(root):
    _write(root, 'a', np.zeros((64, 96, 3), np.uint8), np.zeros((60, 96), np.uint8))
    with pytest.raises(DatasetError, match='image is 64x96 but label is 60x96'):
        load_sample(root, 'a')


def test_a_colour_label_image_is_an_error(root):
    _write(root, 'a', np.zeros((64, 96, 3), np.uint8), np.zeros((64, 96, 3), np.uint8))
    with pytest.raises(DatasetError, match='expected a single-channel 8-bit label'):
        load_sample(root, 'a')


def test_the_dataset_yields_normalised_tensors_at_the_model_input_size(root):
    dataset = AeroscapesDataset(root, ['a', 'b', 'b'], META)
    assert len(dataset) == 3
    image, label = dataset[2]
    assert image.shape == (3, 32, 48) and image.dtype == torch.float32
    assert label.shape == (32, 48) and label.dtype == torch.int64
    assert abs(float(image.mean())) < 1.0  # mean/std normalised, not 0-255
    assert dataset.class_pixels().shape == (3, 12)
    assert dataset.class_pixels()[:, 10].tolist() == [24 * (32 - 4)] * 3


def test_augmented_samples_are_random_crops_that_keep_the_label_values(root):
    dataset = AeroscapesDataset(root, ['a', 'a'], META, crop=(24, 32), seed=3)
    crops = [dataset[0], dataset[1]]
    for epoch in (1, 2):
        dataset.reseed(3, epoch)
        crops.append(dataset[0])
    assert all(image.shape == (3, 24, 32) and label.shape == (24, 32) for image, label in crops)
    assert all(set(label.unique().tolist()) <= {0, 10, IGNORE_LABEL} for _, label in crops)
    assert not any(torch.equal(crops[0][0], image) for image, _ in crops[1:])
    dataset.reseed(3, 2)
    assert torch.equal(dataset[0][0], crops[-1][0])  # the same seed and index, the same sample


def test_without_preload_samples_are_decoded_on_access_and_equal_the_preloaded(root):
    lazy = AeroscapesDataset(root, ['a', 'b'], META, crop=(24, 32), preload=False)
    loaded = AeroscapesDataset(root, ['a', 'b'], META, crop=(24, 32))
    assert lazy.samples is None
    assert np.array_equal(lazy.class_pixels(), loaded.class_pixels())
    for index in range(2):
        assert all(torch.equal(a, b) for a, b in zip(lazy[index], loaded[index], strict=True))
    (root / 'JPEGImages' / 'b.jpg').unlink()
    with pytest.raises(DatasetError, match=r"id 'b': missing JPEGImages/b\.jpg"):
        AeroscapesDataset(root, ['a', 'b'], META, preload=False)


def test_a_crop_larger_than_the_input_is_an_error(root):
    with pytest.raises(DatasetError, match='larger than the input size'):
        AeroscapesDataset(root, ['a'], META, crop=(40, 48))
