"""The experiments of the paper's Results section on the bundled bags, with controls.

Table I (ground truth / deterministic / dropout / bootstraps at λ = 8, T = K = 5) with the
one-pass ``max_prob`` baseline and the controls (placebo, constant, oracle, κ = 0), surprise and
actual cost vs λ (0 … 20), Table II (K = 2 … 10), Table III (T = 2, 3, 4, 5, 10), runtime vs T
and K, perception quality; :mod:`riskaware_nav.report.experiments` runs them and writes each
bag's report and the summary beside the paper's figures. The risk measures (issue 25) plan on
E_Ô[L] (``expected_cost``) and CVaR_α (``cvar`` at λ = 1, α = :data:`CVAR_ALPHA`) of the
deterministic pass, T = 5 dropout passes and K = 5 members. λ and α chosen on validation frames
are :mod:`riskaware_nav.evaluation.validation`'s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from riskaware_nav.evaluation.settings import Setting
from riskaware_nav.evaluation.summaries import summarize_all

if TYPE_CHECKING:
    from collections.abc import Sequence

    from riskaware_nav.evaluation.frames import Evaluation
    from riskaware_nav.evaluation.summaries import MethodSummary, PathRecord

__all__ = [
    'BOOTSTRAPS',
    'BUNDLED_BAGS',
    'CVAR_ALPHA',
    'DEFAULT_PAIRS',
    'PAPER_RISK_WEIGHT',
    'PAPER_TABLE_1',
    'PAPER_TABLE_2',
    'PAPER_TABLE_3',
    'RISK_WEIGHTS',
    'SAMPLES',
    'experiment_settings',
    'pooled_records',
    'pooled_summaries',
]

BUNDLED_BAGS = ('aeroscapes_synth_val', 'mild_shift_synth', 'shifted_synth')
"""The bags shipped in ``bags/``: in-domain (20 frames, Aeroscapes' role), the same 20 scenes
through another sensor and light (a mild shift) and other scenes (16 frames, Kentland's role)."""
DEFAULT_PAIRS = 50
"""Start/goal pairs per frame in the experiments."""
SELECTED = ('max_prob', 'dropout', 'bootstrap')
"""The methods whose λ is chosen on the validation split (over their λ sweep)."""

RISK_WEIGHTS = (0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0)
"""The λ sweep (T = K = 5)."""
BOOTSTRAPS = (2, 3, 4, 5, 6, 7, 8, 9, 10)
"""The K of Table II."""
SAMPLES = (2, 3, 4, 5, 10)
"""The T of Table III."""
PAPER_RISK_WEIGHT = 8.0
"""The paper's λ."""
CVAR_ALPHA = 0.1
"""α of the fixed ``cvar`` rows (λ = 1: CVaR_0.1); the chosen α is the validation's."""

PAPER_TABLE_1: dict[str, float] = {
    'ground_truth': 0.000,
    'deterministic': 0.591,
    'dropout': 0.484,
    'bootstrap': 0.427,
}
"""The paper's Table I: mean surprise on 20 Aeroscapes images, λ = 8."""

PAPER_TABLE_2: dict[str, tuple[float, ...]] = {
    'Aeroscapes': (0.436, 0.437, 0.440, 0.418, 0.435, 0.405, 0.400, 0.395, 0.395),
    'Kentland': (1.018, 1.124, 0.912, 0.892, 0.964, 0.878, 0.850, 0.866, 0.889),
}
"""The paper's Table II: mean surprise for K = 2 … 10 bootstraps, λ = 8."""

PAPER_TABLE_3: dict[str, tuple[float, ...]] = {
    'Aeroscapes': (0.501, 0.476, 0.475, 0.471, 0.477),
    'Kentland': (0.776, 0.704, 0.761, 0.771, 0.79),
}
"""The paper's Table III: mean surprise for T = 2, 3, 4, 5, 10 dropout passes, λ = 8."""


def experiment_settings(max_bootstraps: int = max(BOOTSTRAPS)) -> tuple[Setting, ...]:
    """Return every setting the Results section needs, with K ≤ ``max_bootstraps``.

    Without bootstrap members (``max_bootstraps`` 0) the bootstrap and combined settings are
    left out.
    """
    lam = PAPER_RISK_WEIGHT
    k5 = min(5, max_bootstraps)
    references = [Setting('dropout', lam, 5, 0)]
    out = [Setting('ground_truth', 0.0, 0, 0), Setting('deterministic', 0.0, 0, 0)]
    out += [Setting('max_prob', w, 0, 0, 'max_prob') for w in (lam, *RISK_WEIGHTS)]
    out += [Setting('dropout', w, 5, 0) for w in (lam, *RISK_WEIGHTS)]
    out += [Setting('dropout', lam, t, 0) for t in SAMPLES]
    if max_bootstraps > 0:
        out += [Setting('bootstrap', w, 0, k5) for w in (lam, *RISK_WEIGHTS)]
        out += [Setting('bootstrap', lam, 0, k) for k in BOOTSTRAPS if k <= max_bootstraps]
        references += [Setting('bootstrap', lam, 0, k5), Setting('combined', lam, 5, k5)]
        out += [references[-1], references[-1]._replace(risk_weight=0.0)]
    for s in references:  # the controls of Table I's risk-aware settings
        out += [s._replace(method=c, base=s.method) for c in ('placebo', 'constant', 'oracle')]
    passes = [('deterministic', 0, 0), ('dropout', 5, 0)]
    passes += [('bootstrap', 0, k5)] if max_bootstraps > 0 else []
    for method, t, k in passes:  # the risk measures, one-pass and sampled
        out += [
            Setting(method, 0.0, t, k, 'expected_cost'),
            Setting(method, 1.0, t, k, 'cvar', cvar_alpha=CVAR_ALPHA),
        ]
    return tuple(dict.fromkeys(out))


def pooled_records(evaluations: Sequence[Evaluation]) -> list[PathRecord]:
    """The records of several bags taken together, frame f of bag b renumbered b·stride + f.

    A frame of bag b counts as cluster (b, frame): the CIs resample whole frames of every bag,
    and pairs are matched within their bag.
    """
    stride = 1 + max((r.frame_index for e in evaluations for r in e.records), default=0)
    return [
        r._replace(frame_index=b * stride + r.frame_index)
        for b, evaluation in enumerate(evaluations)
        for r in evaluation.records
    ]


def pooled_summaries(evaluations: Sequence[Evaluation]) -> list[MethodSummary]:
    """The summaries of the records of several bags (of one config) taken together."""
    return summarize_all(evaluations[0].config, pooled_records(evaluations), {})
