"""λ and α chosen on validation frames only, and the answer of the experiments per domain.

The validation bag is an in-domain bag of its own seed (:data:`VALIDATION_SEED`, made as the
bundled one, :data:`VALIDATION_FRAMES` frames, :data:`VALIDATION_PAIRS` pairs per frame) that no
scored table uses. Each family of cost maps (:func:`families`) is swept on it coarsely and the
member with the lowest mean actual cost is chosen (ties: the smaller λ, then the larger α):

- C = L + λ·V̂ (V̂ in cost units) of ``max_prob`` (one pass), dropout (T = 5), bootstraps
  (K = 5) and combined (T = K = 5), λ in :data:`VALIDATION_WEIGHTS`;
- E + λ·(CVaR_α − E) (cost units) of the deterministic pass, dropout and bootstraps, α in
  :data:`CVAR_ALPHAS` and λ in :data:`CVAR_WEIGHTS`.

``expected_cost`` (E_Ô[L], cost units) has no parameter. :func:`answer` compares the chosen
maps per domain (the pooled in-domain bags, then each other bag) by actual cost, paired on the
same start/goal pairs with CIs clustered by (bag, frame), against the deterministic baseline,
the chosen ``max_prob`` and the strongest placebo, and checks issue 25's goal (:class:`Goal`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

from riskaware_nav.evaluation.experiments import pooled_records, pooled_summaries
from riskaware_nav.evaluation.settings import Setting
from riskaware_nav.evaluation.summaries import compare

if TYPE_CHECKING:
    from collections.abc import Sequence

    from riskaware_nav.evaluation.frames import Evaluation
    from riskaware_nav.evaluation.summaries import Comparison, MethodSummary, PathRecord

__all__ = [
    'CVAR_ALPHAS',
    'CVAR_WEIGHTS',
    'VALIDATION_FRAMES',
    'VALIDATION_PAIRS',
    'VALIDATION_SEED',
    'VALIDATION_WEIGHTS',
    'Choice',
    'DomainAnswer',
    'Goal',
    'Row',
    'answer',
    'choose',
    'families',
    'scored_settings',
    'validation_settings',
]

VALIDATION_SEED = 9000
"""The seed of the validation bag's scenes (reserved: no scored bag uses it)."""
VALIDATION_FRAMES = 8
"""Frames of the validation bag."""
VALIDATION_PAIRS = 25
"""Start/goal pairs per validation frame."""
VALIDATION_WEIGHTS = (0.0, 2.0, 4.0, 8.0, 12.0, 16.0, 20.0)
"""The coarse λ grid of C = L + λ·V̂ (a subset of the scored λ sweep)."""
CVAR_ALPHAS = (0.05, 0.1, 0.25, 0.5)
"""The α grid of the ``cvar`` maps."""
CVAR_WEIGHTS = (0.5, 1.0, 2.0, 4.0)
"""The λ grid of the ``cvar`` maps (λ = 1: CVaR_α itself)."""
BASELINE = Setting('deterministic', 0.0, 0, 0)


def families(max_bootstraps: int) -> dict[str, tuple[Setting, ...]]:
    """The swept families by name, each member a setting (K = 5 or all the members there are)."""
    k = min(5, max_bootstraps)
    out = {'max_prob': tuple(Setting('max_prob', w, 0, 0, 'max_prob') for w in VALIDATION_WEIGHTS)}
    passes = [('dropout', 5, 0)] + ([('bootstrap', 0, k), ('combined', 5, k)] if k else [])
    for method, t, b in passes:
        out[method] = tuple(Setting(method, w, t, b) for w in VALIDATION_WEIGHTS)
    tails = [('deterministic', 0, 0), ('dropout', 5, 0)] + ([('bootstrap', 0, k)] if k else [])
    for method, t, b in tails:
        out[f'cvar {method}'] = tuple(
            Setting(method, w, t, b, 'cvar', cvar_alpha=a)
            for a in CVAR_ALPHAS
            for w in CVAR_WEIGHTS
        )
    return out


def validation_settings(max_bootstraps: int) -> tuple[Setting, ...]:
    """The deterministic baseline and every member of :func:`families`."""
    members = [s for family in families(max_bootstraps).values() for s in family]
    return tuple(dict.fromkeys([BASELINE, *members]))


class Choice(NamedTuple):
    """A family's member with the lowest mean actual cost on the validation frames."""

    family: str
    setting: Setting
    validation_actual_cost: tuple[tuple[Setting, float], ...]
    """Every member with its mean actual cost on the validation frames."""


def choose(validation: Evaluation, max_bootstraps: int) -> list[Choice]:
    """Choose each family's member on ``validation`` (lowest actual cost; then λ, then −α)."""
    by_setting = {s.setting: s for s in validation.summaries}
    choices = []
    for name, members in families(max_bootstraps).items():
        costs = tuple(
            (s, by_setting[s].mean_actual_cost)
            for s in members
            if s in by_setting and by_setting[s].paths > by_setting[s].failed_paths
        )
        if costs:
            best = min(costs, key=lambda sc: (sc[1], sc[0].risk_weight, -sc[0].cvar_alpha))
            choices.append(Choice(name, best[0], costs))
    return choices


def scored_settings(settings: Sequence[Setting], choices: Sequence[Choice]) -> tuple[Setting, ...]:
    """``settings`` with the chosen ones and the placebo of each chosen stochastic V̂ map."""
    out = list(settings)
    for choice in choices:
        s = choice.setting
        out.append(s)
        stochastic = s.method in ('dropout', 'bootstrap', 'combined')
        if stochastic and s.measure == 'cost_std' and s.risk_weight > 0:
            out.append(s._replace(method='placebo', base=s.method))
    return tuple(dict.fromkeys(out))


class Row(NamedTuple):
    """A candidate cost map in one domain, paired on the same pairs with each reference."""

    setting: Setting
    summary: MethodSummary
    vs_max_prob: Comparison | None
    vs_placebo: Comparison | None


class DomainAnswer(NamedTuple):
    """The candidates of a domain, cheapest in reality first, and the references they face."""

    domain: str
    bags: tuple[str, ...]
    max_prob: MethodSummary | None
    placebo: MethodSummary | None
    """The strongest placebo (lowest mean actual cost) of the domain."""
    rows: tuple[Row, ...]

    @property
    def choice(self) -> Row | None:
        """The candidate a user should choose here: the lowest mean actual cost."""
        return self.rows[0] if self.rows else None


class Goal(NamedTuple):
    """Issue 25's goal for one candidate (gains = −Δ actual cost vs deterministic)."""

    setting: Setting
    gain: float
    """Pooled in-domain gain."""
    placebo_gain: float
    """The strongest placebo's pooled in-domain gain."""
    beats_max_prob: bool
    """Paired Δ vs the chosen max_prob < 0 pooled in-domain, the CI excluding 0."""
    mild_gain: bool | None
    """Significant gain under the mild shift (None: no mild-shift bag)."""

    @property
    def reached(self) -> bool:
        """Gain ≥ 2 × the placebo's, better than max_prob, a significant mild-shift gain."""
        twice = self.gain >= 2 * max(self.placebo_gain, 0.0)
        return twice and self.beats_max_prob and bool(self.mild_gain)


def _candidates(choices: Sequence[Choice], settings: Sequence[Setting]) -> list[Setting]:
    chosen = [c.setting for c in choices]
    expected = [s for s in settings if s.measure == 'expected_cost']
    return list(dict.fromkeys([BASELINE, *chosen, *expected]))


def _domain(
    name: str,
    evaluations: Sequence[Evaluation],
    choices: Sequence[Choice],
) -> DomainAnswer:
    config = evaluations[0].config
    records = pooled_records(evaluations)
    summaries = {s.setting: s for s in pooled_summaries(evaluations)}
    own: dict[Setting, list[PathRecord]] = {}
    for record in records:
        own.setdefault(record.setting, []).append(record)
    max_prob = next((c.setting for c in choices if c.family == 'max_prob'), None)
    placebos = [s for s in summaries.values() if s.method == 'placebo' and s.paths]
    placebo = min(placebos, key=lambda s: s.mean_actual_cost, default=None)

    def versus(setting: Setting, other: Setting | None) -> Comparison | None:
        if other is None or other == setting:
            return None
        return compare(own[setting], own.get(other, []), seed=config.seed, ci_unit=config.ci_unit)

    rows = [
        Row(
            s,
            summaries[s],
            versus(s, max_prob),
            versus(s, None if placebo is None else placebo.setting),
        )
        for s in _candidates(choices, config.settings)
        if s in summaries and summaries[s].paths > summaries[s].failed_paths
    ]
    rows.sort(key=lambda r: r.summary.mean_actual_cost)
    return DomainAnswer(
        name,
        tuple(e.bag.name for e in evaluations),
        None if max_prob is None else summaries.get(max_prob),
        placebo,
        tuple(rows),
    )


def _gain(summary: MethodSummary | None) -> float:
    c = None if summary is None else summary.vs_deterministic
    return float('nan') if c is None else -c.actual_cost.mean


def answer(
    evaluations: Sequence[Evaluation], choices: Sequence[Choice], *, in_domain: int
) -> tuple[list[DomainAnswer], list[Goal]]:
    """Each domain's answer and each candidate's goal check.

    Domains: the first ``in_domain`` bags pooled, then each other bag alone; the bag right
    after the in-domain ones is the mild shift of the goal.
    """
    domains = [_domain('in-domain (pooled)', evaluations[:in_domain], choices)]
    domains += [_domain(e.bag.name, [e], choices) for e in evaluations[in_domain:]]
    pooled = domains[0]
    mild = {r.setting: r for r in domains[1].rows} if len(domains) > 1 else None
    goals = []
    for row in pooled.rows:
        if row.setting == BASELINE or row.setting.method == 'max_prob':
            continue
        mild_row = None if mild is None else mild.get(row.setting)
        mild_gain = None
        if mild is not None:
            c = None if mild_row is None else mild_row.summary.vs_deterministic
            mild_gain = c is not None and c.actual_cost.high < 0
        goals.append(
            Goal(
                row.setting,
                _gain(row.summary),
                _gain(pooled.placebo),
                row.vs_max_prob is not None and row.vs_max_prob.actual_cost.high < 0,
                mild_gain,
            )
        )
    return domains, goals
