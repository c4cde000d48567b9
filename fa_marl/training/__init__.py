"""What every training command shares: the run folder (config, checkpoints, curves, resume),
the NaN guard, the progress bar, and evaluating the policy mid-run. See
``fa_marl.training.run``, ``fa_marl.training.evaluation`` and ``docs/learners.md``."""

from fa_marl.training.evaluation import evaluate_policy
from fa_marl.training.run import (
    NonFiniteLossError,
    RunConfigMismatch,
    RunFolderError,
    TrainingRun,
    check_finite,
    progress_bar,
    tensorboard_available,
)

__all__ = [
    "NonFiniteLossError",
    "RunConfigMismatch",
    "RunFolderError",
    "TrainingRun",
    "check_finite",
    "evaluate_policy",
    "progress_bar",
    "tensorboard_available",
]
