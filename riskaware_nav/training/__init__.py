"""Training SegNets (needs torch).

The Aeroscapes-layout dataset, the training loop, distributed data parallel and encoder weights.
"""

from __future__ import annotations

from riskaware_nav.training.calibration import (
    CalibrationResult,
    calibrate_checkpoint,
    method_calibration,
)
from riskaware_nav.training.dataset import (
    SPLITS,
    AeroscapesDataset,
    DatasetError,
    dataset_split,
)
from riskaware_nav.training.distributed import (
    process_group,
    ranks_from_env,
)
from riskaware_nav.training.encoder_weights import (
    EncoderWeightsError,
    load_encoder_weights,
)
from riskaware_nav.training.loop import (
    PRECISIONS,
    TrainConfig,
    Trained,
    TrainingError,
    bootstrap_ids,
    resolve_device,
    state_path,
    train,
)
from riskaware_nav.training.scores import (
    Evaluation,
    evaluate,
    scores,
)

__all__ = [
    'PRECISIONS',
    'SPLITS',
    'AeroscapesDataset',
    'CalibrationResult',
    'DatasetError',
    'EncoderWeightsError',
    'Evaluation',
    'TrainConfig',
    'Trained',
    'TrainingError',
    'bootstrap_ids',
    'calibrate_checkpoint',
    'dataset_split',
    'evaluate',
    'load_encoder_weights',
    'method_calibration',
    'process_group',
    'ranks_from_env',
    'resolve_device',
    'scores',
    'state_path',
    'train',
]
