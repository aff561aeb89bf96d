"""The shared vocabulary: Aeroscapes classes, their costs and colours, and method names.

Every layer may import it; it imports nothing of the package.
"""

from __future__ import annotations

from riskaware_nav.semantics.classes import (
    AEROSCAPES_CLASSES,
    DEFAULT_CLASS_COSTS,
    IGNORE_LABEL,
    KENTLAND_CLASSES,
    NUM_CLASSES,
    PALETTE,
    colorize,
)
from riskaware_nav.semantics.names import (
    MEASURES,
    METHODS,
    PRECISION_NAMES,
)

__all__ = [
    'AEROSCAPES_CLASSES',
    'DEFAULT_CLASS_COSTS',
    'IGNORE_LABEL',
    'KENTLAND_CLASSES',
    'MEASURES',
    'METHODS',
    'NUM_CLASSES',
    'PALETTE',
    'PRECISION_NAMES',
    'colorize',
]
