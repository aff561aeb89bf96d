from __future__ import annotations

import numpy as np
import pytest

from riskaware_nav.maps.costmap import CostMapError, cvar_cost, expected_cost, risk_aware_cost
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES

CAR = AEROSCAPES_CLASSES.index('Car')
ROAD = AEROSCAPES_CLASSES.index('Road')


def test_cost_is_class_cost_plus_weighted_uncertainty():
    class_cost = np.array([[1.0, 5.0], [90.0, 20.0]])
    uncertainty = np.array([[0.5, 2.0], [0.0, 10.0]])
    cost = risk_aware_cost(class_cost, uncertainty, 3.0)
    assert cost.dtype == np.float32
    np.testing.assert_allclose(cost, [[2.5, 11.0], [90.0, 50.0]])


def test_zero_risk_weight_is_the_risk_neutral_class_cost():
    class_cost = np.random.default_rng(0).uniform(1, 150, size=(4, 6)).astype(np.float32)
    uncertainty = np.random.default_rng(1).uniform(0, 20, size=(4, 6))
    np.testing.assert_array_equal(risk_aware_cost(class_cost, uncertainty, 0.0), class_cost)


def test_non_traversable_classes_get_infinite_cost():
    labels = np.array([[ROAD, CAR], [CAR, ROAD]], dtype=np.uint8)
    class_cost = np.array([[1.0, 90.0], [90.0, 1.0]])
    cost = risk_aware_cost(class_cost, np.zeros((2, 2)), 1.0, labels=labels, non_traversable=[CAR])
    np.testing.assert_array_equal(cost, [[1.0, np.inf], [np.inf, 1.0]])


@pytest.mark.parametrize(
    ('args', 'kwargs', 'match'),
    [
        ((np.ones((2, 2)), np.ones((2, 2)), -0.1), {}, 'risk_weight'),
        ((np.ones((2, 2)), np.ones((2, 2)), float('nan')), {}, 'risk_weight'),
        ((np.ones((2, 2)), np.ones((2, 3)), 1.0), {}, 'same H×W shape'),
        ((np.ones(4), np.ones(4), 1.0), {}, 'same H×W shape'),
        ((np.full((2, 2), np.nan), np.ones((2, 2)), 1.0), {}, 'class_cost contains NaN'),
        ((np.ones((2, 2)), np.full((2, 2), np.inf), 0.0), {}, 'uncertainty contains NaN or inf'),
        ((np.ones((2, 2)), np.ones((2, 2)), 1.0), {'non_traversable': [CAR]}, 'need the labels'),
        (
            (np.ones((2, 2)), np.ones((2, 2)), 1.0),
            {'labels': np.zeros((3, 2)), 'non_traversable': [CAR]},
            'labels',
        ),
    ],
)
def test_bad_inputs_raise_cost_map_error(args, kwargs, match):
    with pytest.raises(CostMapError, match=match):
        risk_aware_cost(*args, **kwargs)
    assert issubclass(CostMapError, ValueError)


COSTS = [1.0, 10.0, 100.0]
PROBS = np.array([[[0.5, 1.0]], [[0.3, 0.0]], [[0.2, 0.0]]])  # 3 classes × a 1×2 map


def test_expected_cost_is_the_probability_weighted_class_cost():
    cost = expected_cost(PROBS, COSTS)
    assert cost.dtype == np.float32
    np.testing.assert_allclose(cost, [[0.5 * 1 + 0.3 * 10 + 0.2 * 100, 1.0]], rtol=1e-6)


@pytest.mark.parametrize(
    ('alpha', 'expected'),
    [
        (0.1, 100.0),  # the worst 0.1 of the mass lies in the class of cost 100
        (0.2, 100.0),
        (0.3, (0.2 * 100 + 0.1 * 10) / 0.3),
        (0.5, (0.2 * 100 + 0.3 * 10) / 0.5),
        (1.0, 23.5),  # the whole distribution: the expected cost
    ],
)
def test_cvar_is_the_mean_of_the_costliest_alpha_of_the_mass(alpha, expected):
    cost = cvar_cost(PROBS, COSTS, alpha)
    np.testing.assert_allclose(cost, [[expected, 1.0]], rtol=1e-6)
    assert (cost >= expected_cost(PROBS, COSTS) - 1e-4).all()


@pytest.mark.parametrize(
    ('probs', 'costs', 'alpha', 'match'),
    [
        (np.where(PROBS == 1.0, np.nan, PROBS), COSTS, 0.5, 'NaN or infinite'),
        (np.where(PROBS == 1.0, np.inf, PROBS), COSTS, 0.5, 'NaN or infinite'),
        (PROBS, [1.0, np.inf, 100.0], 0.5, 'finite and >= 0'),
        (PROBS, [1.0, -1.0, 100.0], 0.5, 'finite and >= 0'),
        (PROBS, COSTS[:2], 0.5, 'C×H×W probabilities and C class costs'),
        (PROBS * 2, COSTS, 0.5, 'sum to 1'),
        (-PROBS, COSTS, 0.5, '>= 0'),
        (PROBS, COSTS, 0.0, r'alpha must be in \(0, 1\]'),
        (PROBS, COSTS, 1.5, r'alpha must be in \(0, 1\]'),
        (PROBS, COSTS, float('nan'), r'alpha must be in \(0, 1\]'),
    ],
)
def test_risk_maps_refuse_bad_probabilities_costs_and_alpha(probs, costs, alpha, match):
    with pytest.raises(CostMapError, match=match):
        cvar_cost(probs, costs, alpha)
    if 'alpha' not in match:
        with pytest.raises(CostMapError, match=match):
            expected_cost(probs, costs)
