"""What every training command shares: the run folder (config, checkpoints, curves, resume),
the NaN guard and the progress bar. See ``fa_marl.training.run`` and ``docs/learners.md``."""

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
    "progress_bar",
    "tensorboard_available",
]
