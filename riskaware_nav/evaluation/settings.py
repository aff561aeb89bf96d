"""What an evaluation compares: the methods, their settings (λ, T, K, V̂) and the whole config.

A :class:`Setting` is one evaluated configuration; :func:`settings` expands a sweep into them and
:class:`EvaluationConfig` holds them with the pairs, seed, class costs and topics of a run.

Controls (:data:`CONTROLS`) reuse a stochastic method's segmentation with another V̂:
``placebo`` the V̂ of the next frame, ``constant`` the frame's mean V̂ everywhere, ``oracle``
|L − L_gt|; ``kappa0`` adds the method's λ = 0 rows (its averaged labels, no risk term).
``max_prob`` is the one-pass baseline: the deterministic pass with V̂ = L·(1 − max softmax).

The measures ``expected_cost`` and ``cvar`` (:data:`~riskaware_nav.semantics.names.RISK_MEASURES`)
plan on E_Ô[cost] and E + λ·(CVaR_α − E) (λ = 1: CVaR_α; α is the setting's ``cvar_alpha``), in
cost units, for the deterministic pass (one-pass, beside the argmax baseline) and the sampled
methods alike.
``expected_cost`` has no λ (V̂ = 0): its settings have λ = 0 and no controls.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from riskaware_nav.evaluation.metrics import SURPRISE_DEFINITIONS
from riskaware_nav.io.bags import IMAGE_TOPIC, LABEL_TOPIC
from riskaware_nav.semantics.classes import AEROSCAPES_CLASSES, DEFAULT_CLASS_COSTS
from riskaware_nav.semantics.names import MEASURES, RISK_MEASURES

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

    from numpy.typing import NDArray

__all__ = [
    'CI_UNITS',
    'CONFIG_PARAMETERS',
    'CONTROLS',
    'METHODS',
    'REFERENCE',
    'STOCHASTIC',
    'EvaluationConfig',
    'EvaluationError',
    'Setting',
    'settings',
]

METHODS = ('ground_truth', 'deterministic', 'max_prob', 'dropout', 'bootstrap', 'combined')
"""The compared methods: planning on the ground truth, risk-neutral, the one-pass baseline and
three risk-aware ones."""
STOCHASTIC = ('dropout', 'bootstrap', 'combined')
"""The methods with T or K stochastic outputs: they get controls and κ = 0 rows."""
CONTROLS = ('placebo', 'constant', 'oracle', 'kappa0')
"""Controls of each stochastic setting (see the module docstring)."""
CI_UNITS = ('frame', 'path')
"""What a bootstrap resample draws: whole frames with their paths (the default) or paths."""
CONFIG_PARAMETERS = (
    'image_topic',
    'label_topic',
    'methods',
    'controls',
    'risk_weights',
    'samples',
    'bootstraps',
    'measure',
    'cvar_alpha',
    'class_costs',
    'non_traversable',
    'surprise',
    'ci_unit',
    'pairs',
    'seed',
    'unlabelled_cost',
)
"""The parameters of evaluator_node's table that :meth:`EvaluationConfig.from_parameters` reads
(``riskaware-nav evaluate`` has an option for each)."""


class EvaluationError(ValueError):
    """Bad evaluation input: a setting, a label map or a frame that cannot be evaluated."""


class Setting(NamedTuple):
    """One evaluated configuration: method, λ, T (dropout passes), K (bootstrap members), V̂.

    ``num_samples`` and ``num_bootstraps`` are 0 where the method does not use them; the
    risk-neutral methods (ground_truth, deterministic) have λ = 0. A control (``placebo``,
    ``constant``, ``oracle``) names the stochastic method whose segmentation it uses in ``base``.
    ``cvar_alpha``: α of the ``cvar`` measure (0 for every other measure).
    """

    method: str
    risk_weight: float
    num_samples: int
    num_bootstraps: int
    measure: str = 'cost_std'
    base: str = ''
    cvar_alpha: float = 0.0

    @property
    def samples(self) -> int:
        """Number of stochastic outputs combined: T, K, T + K, 1 (one pass) or 0."""
        return {'ground_truth': 0, 'deterministic': 1, 'max_prob': 1}.get(
            self.base or self.method, self.num_samples + self.num_bootstraps
        )

    @property
    def segmenter_method(self) -> str:
        """The segmenter method that gives this setting's labels and V̂."""
        return 'deterministic' if self.method == 'max_prob' else self.base or self.method

    @property
    def segmentation_key(self) -> tuple[str, int, int, str, float]:
        """The settings that share this key share one segmentation of a frame."""
        return (
            self.segmenter_method,
            self.num_samples,
            self.num_bootstraps,
            self.measure,
            self.cvar_alpha,
        )

    @property
    def request(self) -> Setting:
        """The setting whose cost map the graph publishes for this one (a control's base)."""
        if not self.base:
            return self
        return self._replace(method=self.base, base='')

    def label(self) -> str:
        """Short human-readable name, e.g. ``dropout λ=8 T=5`` or ``placebo/dropout λ=8 T=5``."""
        if self.method == 'ground_truth' or (
            self.method == 'deterministic' and self.measure not in RISK_MEASURES
        ):
            return self.method
        name = f'{self.method}/{self.base}' if self.base else self.method
        parts = [name, f'λ={self.risk_weight:g}']
        if self.num_samples:
            parts.append(f'T={self.num_samples}')
        if self.num_bootstraps:
            parts.append(f'K={self.num_bootstraps}')
        if self.measure != 'cost_std' and self.method != 'max_prob':
            parts.append(self.measure)
        if self.measure == 'cvar':
            parts.append(f'α={self.cvar_alpha:g}')
        return ' '.join(parts)


REFERENCE = Setting('dropout', 8.0, 5, 5)
"""The paper's reference choice: λ = 8, T = K = 5."""


def settings(
    methods: Iterable[str],
    risk_weights: Iterable[float],
    samples: Iterable[int],
    bootstraps: Iterable[int],
    *,
    measure: str = 'cost_std',
    controls: Iterable[str] = (),
    cvar_alpha: float = 0.1,
) -> list[Setting]:
    """Return every setting of the sweep (the product of the values each method uses).

    ``controls``: names from :data:`CONTROLS`, added for every stochastic setting with λ > 0;
    ``cvar_alpha``: the α of the ``cvar`` settings.
    """
    weights, ts, ks = list(risk_weights), list(samples), list(bootstraps)
    for name, values, low in (('risk weight', weights, 0), ('T', ts, 1), ('K', ks, 1)):
        if not values or any(not math.isfinite(v) or v < low for v in values):
            msg = f'{name} values must be finite and ≥ {low}, got {values}'
            raise EvaluationError(msg)
    if measure not in MEASURES:
        msg = f'unknown uncertainty measure {measure!r} (choose from {", ".join(MEASURES)})'
        raise EvaluationError(msg)
    if measure == 'expected_cost':
        weights = [0.0]  # V̂ = 0: λ changes nothing
    alpha = cvar_alpha if measure == 'cvar' else 0.0
    if measure == 'cvar' and not 0 < alpha <= 1:
        msg = f'cvar_alpha must be in (0, 1], got {alpha}'
        raise EvaluationError(msg)
    wanted = list(controls)
    if unknown := sorted(set(wanted) - set(CONTROLS)):
        msg = f'unknown controls {unknown} (choose from {", ".join(CONTROLS)})'
        raise EvaluationError(msg)
    out: list[Setting] = []
    for method in methods:
        if method not in METHODS:
            msg = f'unknown method {method!r} (choose from {", ".join(METHODS)})'
            raise EvaluationError(msg)
        if method == 'ground_truth':
            out.append(Setting(method, 0.0, 0, 0))
            continue
        if method == 'deterministic':
            out.append(
                Setting(method, 0.0, 0, 0, 'cost_std' if measure in RISK_MEASURES else measure)
            )
            if measure in RISK_MEASURES:  # the one-pass risk map, beside the argmax baseline
                out.extend(Setting(method, float(w), 0, 0, measure, '', alpha) for w in weights)
            continue
        if method == 'max_prob':
            out.extend(Setting(method, float(w), 0, 0, 'max_prob') for w in weights)
            continue
        if method == 'dropout':
            combos: Iterable[tuple[float, int, int]] = itertools.product(weights, ts, [0])
        elif method == 'bootstrap':
            combos = itertools.product(weights, [0], ks)
        else:
            combos = itertools.product(weights, ts, ks)
        own = [Setting(method, float(w), t, k, measure, '', alpha) for w, t, k in combos]
        out.extend(own)
        for s in own:
            if s.risk_weight <= 0:
                continue
            if 'kappa0' in wanted:
                out.append(s._replace(risk_weight=0.0))
            out.extend(s._replace(method=c, base=method) for c in CONTROLS[:3] if c in wanted)
    return list(dict.fromkeys(out))


@dataclass(frozen=True)
class EvaluationConfig:
    """What to evaluate and how; the defaults are the paper's.

    ``surprise``: one of :data:`~riskaware_nav.evaluation.metrics.SURPRISE_DEFINITIONS`;
    ``ci_unit``: one of :data:`CI_UNITS`.
    """

    settings: tuple[Setting, ...]
    pairs: int = 10
    seed: int = 0
    class_costs: tuple[float, ...] = tuple(float(c) for c in DEFAULT_CLASS_COSTS)
    unlabelled_cost: float | None = None
    non_traversable: tuple[int, ...] = ()
    image_topic: str = IMAGE_TOPIC
    label_topic: str = LABEL_TOPIC
    surprise: str = 'actual'
    ci_unit: str = 'frame'
    cvar_alpha: float = 0.1
    """α of the ``cvar`` measure (the costliest share of each cell's probability mass) of the
    settings made by :meth:`from_parameters`; each setting carries its own."""

    def __post_init__(self) -> None:
        """Reject what no frame could be evaluated with."""
        if self.pairs < 1:
            msg = f'pairs per frame must be ≥ 1, got {self.pairs}'
            raise EvaluationError(msg)
        if len(self.class_costs) != len(AEROSCAPES_CLASSES) or not all(
            c > 0 for c in self.class_costs
        ):
            msg = f'need {len(AEROSCAPES_CLASSES)} positive class costs, got {self.class_costs}'
            raise EvaluationError(msg)
        if not set(self.non_traversable) <= set(range(len(AEROSCAPES_CLASSES))):
            msg = f'non-traversable classes must be class indices, got {self.non_traversable}'
            raise EvaluationError(msg)
        if self.surprise not in SURPRISE_DEFINITIONS:
            msg = f'unknown surprise {self.surprise!r} (choose from {SURPRISE_DEFINITIONS})'
            raise EvaluationError(msg)
        alphas = [self.cvar_alpha] + [s.cvar_alpha for s in self.settings if s.measure == 'cvar']
        if bad := [a for a in alphas if not 0 < a <= 1]:
            msg = f'cvar_alpha must be in (0, 1], got {bad[0]}'
            raise EvaluationError(msg)
        if self.ci_unit not in CI_UNITS:
            msg = f'unknown bootstrap unit {self.ci_unit!r} (choose from {CI_UNITS})'
            raise EvaluationError(msg)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> EvaluationConfig:
        """The config of parameter values of :data:`CONFIG_PARAMETERS`, valid in their table.

        ``non_traversable``: class names ('' names none); ``unlabelled_cost`` < 0: Background's.
        """
        unlabelled = float(values['unlabelled_cost'])
        return cls(
            settings=tuple(
                settings(
                    values['methods'],
                    values['risk_weights'],
                    values['samples'],
                    values['bootstraps'],
                    measure=values['measure'],
                    controls=values['controls'],
                    cvar_alpha=float(values['cvar_alpha']),
                )
            ),
            pairs=int(values['pairs']),
            seed=int(values['seed']),
            class_costs=tuple(float(c) for c in values['class_costs']),
            unlabelled_cost=None if unlabelled < 0 else unlabelled,
            non_traversable=tuple(_class_index(n) for n in values['non_traversable'] if n),
            image_topic=str(values['image_topic']),
            label_topic=str(values['label_topic']),
            surprise=str(values['surprise']),
            ci_unit=str(values['ci_unit']),
            cvar_alpha=float(values['cvar_alpha']),
        )

    @property
    def effective_unlabelled_cost(self) -> float:
        """The cost of unlabelled ground-truth pixels (default: Background's)."""
        return self.class_costs[0] if self.unlabelled_cost is None else self.unlabelled_cost

    @property
    def planned_class_costs(self) -> NDArray[np.float32]:
        """The class costs a segmentation node plans with: +inf for the non-traversable."""
        costs = np.asarray(self.class_costs, dtype=np.float32)
        return np.where(np.isin(np.arange(len(costs)), self.non_traversable), np.inf, costs)


def _class_index(name: str) -> int:
    if name not in AEROSCAPES_CLASSES:
        msg = f'unknown class {name!r} (choose from {", ".join(AEROSCAPES_CLASSES)})'
        raise EvaluationError(msg)
    return AEROSCAPES_CLASSES.index(name)
