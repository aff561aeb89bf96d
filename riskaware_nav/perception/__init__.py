"""The segmentation network and its confidence (needs torch).

SegNet / Bayesian SegNet, checkpoints, the MC-dropout and bootstrap sampler and the uncertainty
of Algorithm 1.
"""

from __future__ import annotations

from riskaware_nav.perception.calibration import CalibrationError, fit_temperature
from riskaware_nav.perception.checkpoint import (
    DROPOUT_CHECKPOINT,
    CheckpointError,
    LoadedModel,
    ModelMeta,
    bootstrap_checkpoint,
    default_weights_dir,
    load_checkpoint,
    save_checkpoint,
)
from riskaware_nav.perception.loading import load_segmenter
from riskaware_nav.perception.model import (
    ARCHITECTURES,
    ModelError,
    SegNet,
    bayesian_segnet,
    build_model,
    segnet,
)
from riskaware_nav.perception.sampler import (
    PRECISIONS,
    SamplerError,
    Segmentation,
    Segmenter,
    resolve_device,
)
from riskaware_nav.perception.threads import pin_thread_pool
from riskaware_nav.perception.uncertainty import (
    ConfidenceEstimate,
    UncertaintyError,
    confidence_estimate,
)

__all__ = [
    'ARCHITECTURES',
    'DROPOUT_CHECKPOINT',
    'PRECISIONS',
    'CalibrationError',
    'CheckpointError',
    'ConfidenceEstimate',
    'LoadedModel',
    'ModelError',
    'ModelMeta',
    'SamplerError',
    'SegNet',
    'Segmentation',
    'Segmenter',
    'UncertaintyError',
    'bayesian_segnet',
    'bootstrap_checkpoint',
    'build_model',
    'confidence_estimate',
    'default_weights_dir',
    'fit_temperature',
    'load_checkpoint',
    'load_segmenter',
    'pin_thread_pool',
    'resolve_device',
    'save_checkpoint',
    'segnet',
]
