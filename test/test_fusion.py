"""Fusion of projected frames into one persistent map, per rule."""

from __future__ import annotations

import itertools
import math
import os
import re

import numpy as np
import pytest

from riskaware_nav.maps import fusion_core
from riskaware_nav.maps.fusion import (
    FUSION_RULES,
    FusedMap,
    FusionError,
    bytes_per_cell,
    check_frame,
    quantise_probabilities,
)
from riskaware_nav.maps.fusion_core import PARALLEL_CELLS
from riskaware_nav.maps.grid import MapGeometry
from riskaware_nav.maps.projection import (
    CameraModel,
    GroundView,
    Projection,
    Window,
    camera_pose,
    image_to_ground,
    look_rotation,
    project_layers,
    quaternion_of,
    view_ground,
)
from riskaware_nav.semantics.classes import IGNORE_LABEL

AREA = MapGeometry(4, 4, 1.0, 0.0, 0.0)
COSTS = np.array([20.0, 5.0, math.inf], np.float32)  # class 2 is not traversable


CORNER = Window(0, 0, 2, 2)


def frame(label: int, uncertainty: float, window: Window = CORNER) -> Projection:
    shape = (window.rows, window.cols)
    layers = (label, [20.0, 5.0, 7.0][label], uncertainty, 1.0)  # the last: seen
    return Projection(window, np.tile(np.float32(layers), (*shape, 1)))


def test_cells_never_seen_are_unknown_and_cost_the_unknown_cost() -> None:
    fused = FusedMap(AREA, 'latest', COSTS)
    fused.fuse(frame(0, 1.0))
    assert fused.coverage() == pytest.approx(4 / 16)
    assert fused.labels[3, 3] == IGNORE_LABEL and math.isnan(fused.uncertainty[3, 3])
    assert np.isposinf(fused.cost(8.0)[3, 3])
    assert fused.cost(8.0, unknown_cost=500.0)[3, 3] == 500.0
    assert fused.cost(8.0)[0, 0] == pytest.approx(28.0)


def test_latest_keeps_the_newest_frame() -> None:
    fused = FusedMap(AREA, 'latest', COSTS)
    fused.fuse(frame(0, 1.0))
    fused.fuse(frame(1, 9.0))
    assert fused.labels[0, 0] == 1 and fused.uncertainty[0, 0] == 9.0


def test_min_uncertainty_keeps_the_most_certain_frame() -> None:
    fused = FusedMap(AREA, 'min_uncertainty', COSTS)
    fused.fuse(frame(0, 1.0))
    fused.fuse(frame(1, 9.0))
    fused.fuse(frame(1, 2.0, Window(1, 1, 2, 2)))
    assert fused.labels[0, 0] == 0 and fused.uncertainty[0, 0] == 1.0
    assert fused.labels[2, 2] == 1  # only the last frame saw it


def test_bayesian_weighs_votes_by_confidence_and_widens_uncertainty_on_disagreement() -> None:
    fused = FusedMap(AREA, 'bayesian', COSTS)
    fused.fuse(frame(0, 0.0))  # w = 1
    fused.fuse(frame(1, 3.0))  # w = 0.1
    fused.fuse(frame(1, 3.0))  # w = 0.1: class 0 still wins, 1 against 0.2
    assert fused.labels[0, 0] == 0 and fused.class_cost[0, 0] == 20.0
    w = np.array([1.0, 0.1, 0.1])
    mean = (w @ [20.0, 5.0, 5.0]) / w.sum()
    variance = (w @ [400.0, 34.0, 34.0]) / w.sum() - mean**2
    assert fused.uncertainty[0, 0] == pytest.approx(math.sqrt(variance), rel=1e-5)
    for _ in range(10):
        fused.fuse(frame(1, 3.0))
    assert fused.labels[0, 0] == 1 and fused.class_cost[0, 0] == 5.0


def test_a_class_not_to_be_traversed_costs_infinity_in_every_rule() -> None:
    for rule in ('latest', 'min_uncertainty', 'bayesian'):
        fused = FusedMap(AREA, rule, COSTS)
        fused.fuse(frame(2, 1.0))
        assert np.isposinf(fused.cost(8.0)[0, 0]), rule


def test_invalid_cells_and_bad_layers_leave_the_map_alone() -> None:
    fused = FusedMap(AREA, 'latest', COSTS)
    projection = frame(0, 1.0)
    projection.stack[0, 0, -1] = 0.0  # not seen
    projection.layers[2][0, 1] = np.nan
    assert fused.fuse(projection) == 2
    assert fused.labels[0, 0] == IGNORE_LABEL and fused.labels[0, 1] == IGNORE_LABEL


def test_memory_is_fixed_by_the_area() -> None:
    assert FusedMap(AREA, 'latest', COSTS).nbytes == 16 * 9
    assert FusedMap(AREA, 'bayesian', COSTS).nbytes == 16 * (9 + 4 * 16)  # 3 + 3 padded
    assert FusedMap(AREA, 'log_probability', COSTS).nbytes == 16 * (9 + 4 * 4)  # 3, padded
    for rule in FUSION_RULES:  # what the mapping node's cell bound is stated in
        for classes in (3, 12, 14):
            fused = FusedMap(AREA, rule, np.ones(classes, np.float32))
            assert fused.nbytes == 16 * bytes_per_cell(rule, classes)
    assert bytes_per_cell('bayesian', 12) == 73 and bytes_per_cell('latest', 12) == 9
    assert bytes_per_cell('log_probability', 12) == 57


def test_an_unknown_rule_is_refused() -> None:
    with pytest.raises(FusionError, match="unknown fusion rule 'mean'"):
        FusedMap(AREA, 'mean', COSTS)


def test_bayesian_matches_a_float64_reference_on_random_frames() -> None:
    area = MapGeometry(30, 70, 1.0, 0.0, 0.0)  # rows longer than the core reads ahead
    costs = np.array([20.0, 140.0, 5.0, 1.0, 90.0], np.float32)
    rng = np.random.default_rng(3)
    fused = FusedMap(area, 'bayesian', costs)
    votes = np.zeros((30, 70, 5))
    sums = np.zeros((3, 30, 70))
    for _ in range(6):
        labels = rng.integers(0, 5, (30, 70))
        uncertainty = rng.uniform(0.0, 4.0, (30, 70)).astype(np.float32)
        seen = rng.random((30, 70)) < 0.8
        stack = np.stack([labels, costs[labels], uncertainty, seen], axis=-1).astype(np.float32)
        assert fused.fuse(Projection(Window(0, 0, 30, 70), stack)) == np.count_nonzero(seen)
        w = np.where(seen, 1.0 / (1.0 + uncertainty.astype(np.float64) ** 2), 0.0)
        gained = np.take_along_axis(votes, labels[..., None], -1) + w[..., None]
        np.put_along_axis(votes, labels[..., None], gained, -1)
        sums += w * np.stack([np.ones_like(w), costs[labels], uncertainty**2 + costs[labels] ** 2])
    known = sums[0] > 0
    np.testing.assert_array_equal(fused.known(), known)
    top = np.sort(votes, axis=-1)
    clear = known & (top[..., -1] - top[..., -2] > 1e-4)  # no near-tie between two classes
    np.testing.assert_array_equal(fused.labels[clear], votes.argmax(-1)[clear])
    np.testing.assert_array_equal(fused.class_cost[known], costs[fused.labels[known]])
    mean = sums[1][known] / sums[0][known]
    spread = np.sqrt(np.maximum(sums[2][known] / sums[0][known] - mean**2, 0.0))
    np.testing.assert_allclose(fused.uncertainty[known], spread, rtol=1e-3, atol=2e-2)


def test_a_projected_frame_sets_exactly_the_cells_it_sees() -> None:
    area = MapGeometry(400, 400, 0.5, -100.0, -100.0)
    camera = CameraModel(100.0, 100.0, 79.5, 59.5, 120, 160)
    tilted = camera_pose([0.0, 0.0, 50.0], quaternion_of(look_rotation(0.3, math.radians(30))))
    labels = np.ones((120, 160), np.uint8)
    layers = [labels, COSTS[labels], np.full((120, 160), 0.5, np.float32)]
    projection = project_layers(camera, tilted, area, layers, max_range=40.0)
    assert projection.stack.shape[2] == 4 and len(projection.layers) == 3
    fused = FusedMap(area, 'bayesian', COSTS)
    assert fused.fuse(projection) == np.count_nonzero(projection.valid) > 0
    r0, c0, rows, cols = projection.window
    np.testing.assert_array_equal(fused.known()[r0 : r0 + rows, c0 : c0 + cols], projection.valid)
    assert fused.coverage() * 400 * 400 == np.count_nonzero(projection.valid)


def test_a_frame_that_sets_no_cell_is_not_counted_and_a_stack_without_its_mask_is_refused() -> (
    None
):
    fused = FusedMap(AREA, 'bayesian', COSTS)
    unseen = frame(0, 1.0)
    unseen.stack[..., -1] = 0.0
    assert fused.fuse(unseen) == 0 and fused.frames == 0 and fused.coverage() == 0.0
    with pytest.raises(FusionError, match=r'2×2×4 float32 stack \(labels, L, V̂, seen\)'):
        fused.fuse(Projection(CORNER, frame(0, 1.0).stack[..., :3]))


def frame_layers(label: int = 1, uncertainty: float = 1.0) -> list[np.ndarray]:
    labels = np.full((3, 4), label, np.uint8)
    return [labels, np.full((3, 4), 5.0, np.float32), np.full((3, 4), uncertainty, np.float32)]


@pytest.mark.parametrize(
    ('costs', 'risk_weight', 'layers', 'message'),
    [
        (COSTS, math.nan, frame_layers(), 'risk_weight must be a finite number in [0, 1e+06]'),
        (COSTS, -1.0, frame_layers(), 'risk_weight must be a finite number in [0, 1e+06], got -1'),
        (COSTS, math.inf, frame_layers(), 'risk_weight must be a finite number in [0, 1e+06]'),
        ([math.nan] * 3, 8.0, frame_layers(), 'class cost 0 must be in (0, 1e+06] or +inf'),
        ([5.0, 0.0, 1.0], 8.0, frame_layers(), 'got 0.0 (1 of 3 bad)'),
        ([5.0, -math.inf], 8.0, frame_layers(), 'class cost 1 must be in'),
        ([], 8.0, frame_layers(), 'number of class costs must be in 1..254, got 0'),
        (COSTS, 8.0, frame_layers(label=7), '12 labels without a class cost (largest 7)'),
        (COSTS, 8.0, frame_layers(uncertainty=math.nan), '12 uncertainty cells are NaN'),
        (COSTS, 8.0, frame_layers(uncertainty=-1.0), '(e.g. -1.0): V̂ must be finite and >= 0'),
    ],
)
def test_a_frame_with_bad_values_is_refused_before_it_reaches_the_map(
    costs: object, risk_weight: float, layers: list[np.ndarray], message: str
) -> None:
    with pytest.raises(FusionError, match=re.escape(message)):
        check_frame(np.asarray(costs, np.float32), risk_weight, layers, max_cost=1e6)


def test_a_good_frame_passes_with_unknown_labels_and_untraversable_classes() -> None:
    layers = frame_layers(label=2)  # class 2 costs +inf
    layers[0][0, 0] = IGNORE_LABEL
    costs = check_frame(COSTS, 8.0, layers, max_cost=1e6)
    assert costs.dtype == np.float32 and np.isposinf(costs[2])


def test_bayesian_uncertainty_stays_exact_over_many_agreeing_frames() -> None:
    # Issue 22: as E[x²] − E[x]² in float32 sums this was 0 after 100 frames, 0.47 after 1000.
    costs = np.array([150.0, 5.0], np.float32)
    fused = FusedMap(AREA, 'bayesian', costs)
    one = Projection(CORNER, np.tile(np.float32([0, 150.0, 0.05, 1.0]), (2, 2, 1)))
    for n in range(1, 1001):
        fused.fuse(one)
        if n in (10, 100, 1000):
            assert fused.uncertainty[0, 0] == pytest.approx(0.05, rel=1e-3), n


def nadir_view(
    window: Window = CORNER, area: MapGeometry = AREA, *, exact: bool = True
) -> GroundView:
    """A nadir camera whose pixels land one to one on the cells of ``window`` (1 m cells).

    Not ``exact``: near it (a pixel's centre on a cell's edge may land on either cell).
    """
    rows, cols = window.rows, window.cols
    camera = CameraModel(10.0, 10.0, (cols - 1) / 2, (rows - 1) / 2, rows, cols)
    x = area.origin_x + window.col0 + cols / 2
    y = area.origin_y + area.height - window.row0 - rows / 2
    pose = camera_pose([x, y, 10.0], quaternion_of(look_rotation(math.pi / 2, 0.0)))
    view = view_ground(camera, pose, area, max_range=1e3)
    assert view.window == window or not exact
    return view


def posterior_frame(quanta: object, window: Window = CORNER) -> tuple[GroundView, np.ndarray]:
    """A window-filling frame whose every pixel has the class probabilities ``quanta``."""
    probabilities = np.tile(np.asarray(quanta, np.uint8), (window.rows, window.cols, 1))
    return nadir_view(window), probabilities


def cost_std(posterior: np.ndarray, costs: np.ndarray) -> np.ndarray:
    """(Σ pₖ (Lₖ − E[L])²)^½ of posteriors … × classes, in float64."""
    mean = posterior @ costs / posterior.sum(-1)
    return np.sqrt(((costs - mean[..., None]) ** 2 * posterior).sum(-1) / posterior.sum(-1))


def test_log_probability_uncertainty_falls_with_every_agreeing_view() -> None:
    fused = FusedMap(AREA, 'log_probability', COSTS[:2])
    projection, probabilities = posterior_frame([178, 77])  # p = 0.7, 0.3
    spreads = []
    for _ in range(30):
        assert fused.fuse(projection, probabilities) == 4
        spreads.append(float(fused.uncertainty[0, 0]))
    assert fused.labels[0, 0] == 0 and fused.class_cost[0, 0] == 20.0
    assert spreads[0] == pytest.approx(15 * math.sqrt(178 * 77) / 255, rel=1e-5)
    assert all(b < a for a, b in itertools.pairwise(spreads))
    assert spreads[-1] < 0.01 * spreads[0]


def test_log_probability_uncertainty_grows_where_views_disagree() -> None:
    fused = FusedMap(AREA, 'log_probability', COSTS[:2])
    fused.fuse(*posterior_frame([230, 25]))
    agreed = float(fused.uncertainty[0, 0])
    fused.fuse(*posterior_frame([25, 230]))  # as sure of the other class
    assert fused.uncertainty[0, 0] > agreed
    assert fused.uncertainty[0, 0] == pytest.approx(7.5, rel=1e-5)  # an even posterior: 15 / 2
    fused.fuse(*posterior_frame([25, 230]))
    assert fused.labels[0, 0] == 1 and fused.class_cost[0, 0] == 5.0


def test_log_probability_tempers_each_view_by_the_view_weight() -> None:
    halved = FusedMap(AREA, 'log_probability', COSTS[:2], view_weight=0.5)
    whole = FusedMap(AREA, 'log_probability', COSTS[:2])
    frame_ = posterior_frame([200, 55])
    for _ in range(2):
        halved.fuse(*frame_)
    whole.fuse(*frame_)
    assert halved.uncertainty[0, 0] == pytest.approx(whole.uncertainty[0, 0], rel=1e-5)


def test_log_probability_marks_a_class_not_to_be_traversed_and_keeps_its_uncertainty_finite() -> (
    None
):
    fused = FusedMap(AREA, 'log_probability', COSTS)
    fused.fuse(*posterior_frame([25, 25, 205]))
    assert fused.labels[0, 0] == 2 and np.isposinf(fused.cost(8.0)[0, 0])
    posterior = np.array([25.0, 25.0, 205.0]) / 255
    assert fused.uncertainty[0, 0] == pytest.approx(cost_std(posterior, np.array([20, 5, 20])))


@pytest.mark.parametrize(
    'costs',
    [
        [20.0, 140.0, 5.0, 1.0, 90.0],
        [20.0, 140.0, 5.0, 1.0, 90.0, 3.0, 150.0, 10.0, 2.0, 60.0, 30.0, 8.0],  # the core's 12
    ],
)
def test_log_probability_matches_a_float64_reference_over_ten_thousand_updates(
    costs: list[float],
) -> None:
    area = MapGeometry(3, 20, 1.0, 0.0, 0.0)  # rows longer than the core reads ahead
    classes = len(costs)
    weight, floor = 0.05, 1e-12
    fused = FusedMap(area, 'log_probability', np.array(costs, np.float32), view_weight=weight)
    rng = np.random.default_rng(5)
    view = nadir_view(Window(0, 0, 3, 20), area)
    log_posterior = np.zeros((3, 20, classes))
    met = [math.inf, 0.0]  # the least and largest V̂ checked
    for n in range(10_000):
        # Views that disagree at random (the log-posterior wanders: cells are often unsure),
        # in spells where one class is favoured (cells also reach the floor).
        favoured = 40.0 * (np.arange(classes) == n // 1000) if n % 2000 >= 1000 else 0.0
        quanta = quantise_probabilities(rng.dirichlet(np.ones(classes) + favoured, (3, 20)))
        assert fused.fuse(view, quanta) == 60
        log_posterior += weight * np.log(np.maximum(quanta, 0.25) / 255.0)
        log_posterior -= np.logaddexp.reduce(log_posterior, axis=-1, keepdims=True)
        log_posterior = np.log(np.maximum(np.exp(log_posterior), floor))
        if n % 97 == 0:
            reference = cost_std(np.exp(log_posterior), np.array(costs))
            np.testing.assert_allclose(fused.uncertainty, reference, rtol=1e-3, atol=1e-3)
            met = [min(met[0], reference.min()), max(met[1], reference.max())]
            top = np.sort(log_posterior, axis=-1)
            clear = top[..., -1] - top[..., -2] > 1e-4
            np.testing.assert_array_equal(fused.labels[clear], log_posterior.argmax(-1)[clear])
    assert met[0] < 1e-3 and met[1] > 20.0  # sure cells and unsure ones were checked


def test_log_probability_refuses_missing_or_bad_probabilities() -> None:
    fused = FusedMap(AREA, 'log_probability', COSTS)
    projection, probabilities = posterior_frame([25, 25, 205])
    with pytest.raises(FusionError, match='needs 2×2×3 uint8 class probabilities per frame'):
        fused.fuse(projection)
    with pytest.raises(FusionError, match=r'got \(2, 2, 2\) uint8'):
        fused.fuse(projection, probabilities[..., :2])
    with pytest.raises(FusionError, match=r'got \(2, 3, 3\) uint8'):
        fused.fuse(projection, np.zeros((2, 3, 3), np.uint8))
    with pytest.raises(FusionError, match='log_probability fusion needs a ground view'):
        fused.fuse(frame(0, 1.0), probabilities)
    with pytest.raises(FusionError, match='bayesian fusion needs a projection of labels'):
        FusedMap(AREA, 'bayesian', COSTS).fuse(projection)
    for bad in (math.nan, math.inf, -0.5, 1.5):
        with pytest.raises(FusionError, match='1 class probabilities are NaN or outside'):
            quantise_probabilities(np.array([0.2, 0.8, bad]))
    with pytest.raises(FusionError, match=r'view_weight must be in \(0, 1\], got 0.0'):
        FusedMap(AREA, 'log_probability', COSTS, view_weight=0.0)
    assert fused.fuse(projection, probabilities) == 4 and fused.nbytes == 16 * (9 + 4 * 4)


def test_quantised_probabilities_are_within_half_a_level() -> None:
    p = np.random.default_rng(1).dirichlet(np.ones(12), 1000)
    assert np.abs(quantise_probabilities(p) / 255.0 - p).max() <= 1 / 510 + 1e-7


def test_log_probability_reads_probabilities_quantised_to_fewer_levels() -> None:
    coarse = FusedMap(AREA, 'log_probability', COSTS[:2])
    fine = FusedMap(AREA, 'log_probability', COSTS[:2])
    p = np.array([0.8, 0.2])
    projection, _ = posterior_frame([0, 0])
    quanta = quantise_probabilities(np.tile(p, (2, 2, 1)), 15)
    assert quanta[0, 0].tolist() == [12, 3]
    coarse.fuse(projection, quanta, 15)
    fine.fuse(projection, quantise_probabilities(np.tile(p, (2, 2, 1))))
    assert coarse.uncertainty[0, 0] == pytest.approx(fine.uncertainty[0, 0], rel=1e-5)
    with pytest.raises(FusionError, match=r'probability levels must be in 1\.\.255, got 0'):
        coarse.fuse(projection, quanta, 0)


def centre_cell_uncertainty(height: float, pitch: float, *, geometry: bool, tau: float) -> float:
    """V̂ of the cell under the image centre after one view of p = (0.9, 0.1) everywhere."""
    area = MapGeometry(200, 200, 1.0, -100.0, -100.0)
    camera = CameraModel(20.0, 20.0, 10.0, 10.0, 21, 21)
    rotation = quaternion_of(look_rotation(math.pi / 2, pitch))
    x, y = image_to_ground(camera, camera_pose([0.0, 0.0, height], rotation), 10.0, 10.0)
    pose = camera_pose([0.5 - x, 0.5 - y, height], rotation)  # the centre ray hits (0.5, 0.5)
    fused = FusedMap(area, 'log_probability', COSTS[:2], view_weight=tau, view_geometry=geometry)
    probabilities = np.tile(np.uint8([230, 25]), (21, 21, 1))
    assert fused.fuse(view_ground(camera, pose, area, max_range=1e3), probabilities) > 0
    return float(fused.uncertainty[99, 100])


@pytest.mark.parametrize(
    ('height', 'pitch', 'level'),
    [
        (10.0, 0.0, 16),  # nadir, pixels of 0.5 m finer than the 1 m cells: w = 1
        (10.0, math.radians(40), 12),  # oblique: w = cos 40° = 0.766 (GSD 0.75 m, still fine)
        (40.0, 0.0, 8),  # farther: pixels of 2 m over 1 m cells, w = 1/2
    ],
)
def test_view_geometry_weighs_a_view_by_the_documented_formula(
    height: float, pitch: float, level: int
) -> None:
    weighted = centre_cell_uncertainty(height, pitch, geometry=True, tau=0.8)
    reference = centre_cell_uncertainty(height, pitch, geometry=False, tau=0.8 * level / 16)
    assert weighted == pytest.approx(reference, rel=1e-6)


def test_a_more_oblique_or_farther_view_counts_less_and_weights_are_off_by_default() -> None:
    nadir = centre_cell_uncertainty(10.0, 0.0, geometry=True, tau=1.0)
    assert nadir == pytest.approx(centre_cell_uncertainty(10.0, 0.0, geometry=False, tau=1.0))
    oblique = [
        centre_cell_uncertainty(10.0, math.radians(a), geometry=True, tau=1.0)
        for a in (20, 40, 60)
    ]
    farther = [centre_cell_uncertainty(h, 0.0, geometry=True, tau=1.0) for h in (30.0, 40.0, 80.0)]
    for spreads in (oblique, farther):  # less weight: a flatter posterior, a larger V̂
        assert nadir < spreads[0] < spreads[1] < spreads[2]
    assert FusedMap(AREA, 'log_probability', COSTS).view_geometry is False


def test_log_probability_sees_the_cells_a_warped_projection_sees_with_their_pixels() -> None:
    area = MapGeometry(400, 400, 0.5, -100.0, -100.0)
    camera = CameraModel(100.0, 100.0, 79.5, 59.5, 120, 160)
    tilted = camera_pose([0.0, 0.0, 50.0], quaternion_of(look_rotation(0.3, math.radians(30))))
    pixel = np.arange(120 * 160).reshape(120, 160)
    warped = project_layers(camera, tilted, area, [pixel // 160, pixel % 160], max_range=40.0)
    fused = FusedMap(area, 'log_probability', COSTS[:2])
    view = view_ground(camera, tilted, area, max_range=40.0)
    assert view.window == warped.window
    # Class 0's quantum tells which pixel (row mod 2, col mod 3) a cell read: V̂ shows it.
    row, col = np.mgrid[0:120, 0:160]
    probabilities = np.stack([40 * (row % 2) + 60 * (col % 3) + 5, np.full((120, 160), 5)], -1)
    assert fused.fuse(view, probabilities.astype(np.uint8)) == np.count_nonzero(warped.valid)
    r0, c0, rows, cols = view.window
    np.testing.assert_array_equal(fused.known()[r0 : r0 + rows, c0 : c0 + cols], warped.valid)
    rows_read, cols_read = (layer[warped.valid].astype(int) for layer in warped.layers)
    posterior = 40 * (rows_read % 2) + 60 * (cols_read % 3) + 5
    spread = fused.uncertainty[r0 : r0 + rows, c0 : c0 + cols][warped.valid]
    p = posterior / (posterior + 5.0)
    np.testing.assert_allclose(spread, 15.0 * np.sqrt(p * (1 - p)), rtol=1e-5)


def test_log_probability_layers_read_once_are_those_read_after_every_frame() -> None:
    # A frame updates only the posteriors; reading the map makes the layers of every cell fused
    # since: after one frame or many, after a class-cost change, before a rolling-window move.
    area = MapGeometry(6, 8, 1.0, 0.0, 0.0)
    costs = np.array([20.0, 140.0, 5.0, math.inf, 90.0], np.float32)
    every, once = (FusedMap(area, 'log_probability', costs) for _ in range(2))
    rng = np.random.default_rng(9)
    for n in range(40):
        r0, c0 = (int(x) for x in rng.integers(0, [4, 5]))
        rows = int(rng.integers(1, 7 - r0))
        if n >= 20:  # the last frames only in the top rows: the others keep what they had
            r0, rows = 0, min(rows, 2)
        window = Window(r0, c0, rows, int(rng.integers(1, 9 - c0)))
        view = nadir_view(window, every.area, exact=False)
        size = (view.camera.height, view.camera.width)
        quanta = quantise_probabilities(rng.dirichlet(np.ones(5), size))
        if n == 20:  # the cells fused so far keep the L of the costs they were fused with
            every.class_costs = once.class_costs = costs[[1, 0, 2, 3, 4]]
        assert every.fuse(view, quanta) == once.fuse(view, quanta) > 0
        every.read_layers()
        if n == 30:
            assert every.recentre(6.5, 4.5) and once.recentre(6.5, 4.5)
    assert once.read_layers() > 0 and once.read_layers() == 0
    for name in ('labels', 'class_cost', 'uncertainty'):
        np.testing.assert_array_equal(getattr(once, name), getattr(every, name), err_msg=name)
    assert 0 < once.coverage() < 1
    known = once.class_cost[once.known()]
    assert np.isin(known, costs).all() and (known == 140.0).any() and (known == 20.0).any()


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason='one CPU: nothing runs in parallel')
@pytest.mark.parametrize('geometry', [False, True])
def test_log_probability_fuses_and_reads_a_large_window_on_several_threads_as_on_one(
    monkeypatch: pytest.MonkeyPatch, geometry: bool
) -> None:
    area = MapGeometry(640, 640, 0.5, -160.0, -160.0)
    camera = CameraModel(100.0, 100.0, 79.5, 59.5, 120, 160)
    costs = np.array([20.0, 140.0, 5.0, math.inf, 90.0, 1.0, 60.0, 150.0, 2.0], np.float32)
    rng = np.random.default_rng(4)
    views = []
    for k in range(6):
        tilt = quaternion_of(look_rotation(0.5 * k, math.radians(5 * k)))
        pose = camera_pose([6.0 * k - 15.0, 4.0 * k - 10.0, 100.0], tilt)
        view = view_ground(camera, pose, area, max_range=1e3)
        quanta = quantise_probabilities(rng.dirichlet(np.full(len(costs), 0.3), (120, 160)))
        views.append((view, quanta))
    assert min(view.window.rows * view.window.cols for view, _ in views) >= PARALLEL_CELLS
    threaded, alone = (
        FusedMap(area, 'log_probability', costs, view_weight=0.7, view_geometry=geometry)
        for _ in range(2)
    )
    for fused, cells in ((threaded, PARALLEL_CELLS), (alone, area.height * area.width + 1)):
        monkeypatch.setattr(fusion_core, 'PARALLEL_CELLS', cells)
        for n, (view, quanta) in enumerate(views):
            assert fused.fuse(view, quanta) > 0
            if n == 2:
                fused.read_layers()  # a read between frames as well
        fused.read_layers()
    for name in ('labels', 'class_cost', 'uncertainty'):
        np.testing.assert_array_equal(getattr(threaded, name), getattr(alone, name), err_msg=name)
    assert 0.1 < threaded.coverage() < 1
