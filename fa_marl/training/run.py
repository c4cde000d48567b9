"""``TrainingRun``: the one run-folder layout every training command writes, and resume.

Layout (``docs/learners.md`` shows it with an example loop)::

    OUT/
      config.json              what defines the run: method, seed, training config, env config
                               (compared on resume), plus the command and code version
      sessions.json            one entry per start of the command: time, command, code
                               version, the step it resumed from
      checkpoints/
        last.pt   + last.json  the latest resume state (model, optimisers, buffer, RNG
                               states, counters: whatever the learner saves) + its manifest
        best.pt   + best.json  the best-scoring export so far (what the Policy loads) +
                               its manifest (with ``score`` and ``step``)
        step_NNNNNNNNN.pt      with ``save(..., keep_export=True)``: the export of every
                  + .json      evaluated step (a checkpoint can then be chosen afterwards
                               by another criterion than ``score``)
      csv/scalars/NAME.csv     the curves, one ``step,value`` file per scalar (TorchRL's
                               ``CSVLogger``)
      tensorboard/             TensorBoard event files (TorchRL's ``TensorboardLogger``;
                               only when the ``tensorboard`` package is installed)

Checkpoints are written atomically (``atomic_torch_save``), the state first, its manifest
(``fa_marl.common.manifest.write_manifest``) after; an interrupted writer leaves the previous
checkpoint in place. ``last.pt`` is authoritative: it carries the counters and the number of
CSV rows logged up to it.

Resume: constructing a ``TrainingRun`` on a folder that holds ``config.json`` checks that
the new config equals the stored one (``RunConfigMismatch`` names the differing keys;
``restart=True`` clears the folder's run files and starts over). ``load_latest()`` then
returns the state saved by the last ``save`` (None on a fresh run) and cuts every CSV back
to the rows logged up to that checkpoint, so rows logged after it (work lost with the
interruption) are not repeated: a resumed run's CSVs equal an uninterrupted run's.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import os
import shlex
import shutil
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from fa_marl.common.files import (
    atomic_torch_save,
    atomic_write_bytes,
    atomic_write_json,
    file_sha256,
    to_jsonable,
)
from fa_marl.common.manifest import ManifestError, manifest_path, read_manifest, write_manifest
from fa_marl.common.provenance import code_version

RUN_FORMAT = "fa_marl.training.run/1"
CHECKPOINT_FORMAT = "fa_marl.training.checkpoint/1"
CONFIG = "config.json"
SESSIONS = "sessions.json"
CHECKPOINTS = "checkpoints"
LAST = "last.pt"
BEST = "best.pt"
CSV_DIR = "csv"
TENSORBOARD_DIR = "tensorboard"
#: the entries a run folder owns (``restart=True`` removes these and nothing else)
OWNED = (CONFIG, SESSIONS, CHECKPOINTS, CSV_DIR, TENSORBOARD_DIR)
#: the ``config.json`` entries a resume must match
COMPARED = ("method", "seed", "train_config", "env_config")


class RunFolderError(RuntimeError):
    """A folder that is not a run folder, or a run used out of order; names the problem."""


class RunConfigMismatch(RunFolderError):
    """Resuming with a config other than the run's; ``differences`` lists the dotted keys."""

    def __init__(self, message: str, differences: list[str]) -> None:
        super().__init__(message)
        self.differences = differences


class NonFiniteLossError(RuntimeError):
    """A NaN or infinite loss; the message names the losses, the step and the checkpoint
    that was kept."""


def check_finite(losses: dict[str, Any], step: int, kept: str | None = None) -> None:
    """Raise ``NonFiniteLossError`` if any value of ``losses`` (floats or tensors) is NaN or
    infinite. Call it BEFORE ``save``: the last good checkpoint then stays as it was.
    ``kept`` (e.g. ``run.describe_last()``) is added to the message."""
    bad = []
    for name, value in losses.items():
        if value is None:
            continue
        if hasattr(value, "detach"):
            import torch

            finite = bool(torch.isfinite(value.detach()).all())
            shown = value.detach().flatten()[:4].tolist()
        else:
            finite = math.isfinite(float(value))
            shown = float(value)
        if not finite:
            bad.append(f"{name}={shown}")
    if bad:
        where = f"; {kept}" if kept else ""
        raise NonFiniteLossError(
            f"non-finite loss at step {step}: {', '.join(bad)}; training stopped{where}"
        )


def progress_bar(
    total: int | None,
    initial: int = 0,
    desc: str | None = None,
    unit: str = "step",
    disable: bool | None = None,
):
    """A tqdm bar that starts at ``initial`` (a resumed run's counter). ``disable=None``
    hides it when stderr is not a terminal (logs, CI)."""
    from tqdm.auto import tqdm

    if disable is None:
        disable = not sys.stderr.isatty()
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, disable=disable, leave=False)


def tensorboard_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("tensorboard") is not None


class TrainingRun:
    """A training command's run folder: config, checkpoints, curves, resume.

    Args:
        out: the run folder (created if missing; an existing one is resumed).
        method: the learner's name (``td3``, ...), written to every manifest.
        config: the training config (a dataclass or a dict), compared on resume.
        env_config: the env config trained on (``EnvConfig`` or its dict), compared on resume
            and written to every manifest.
        seed: the training seed, compared on resume.
        command: the command line (default: ``sys.argv``), recorded, never compared.
        restart: start over in a folder that holds another run (its run files are removed).
        tensorboard: write TensorBoard curves: True (the ``tensorboard`` package must be
            installed), False, or None (when installed; otherwise a warning says so).
        manifest_extra: entries added to every checkpoint manifest (e.g.
            ``{"layout": fa_marl.algos.checkpointed.layout_record(env_config)}``).
        best_mode: ``"max"`` (default) or ``"min"``: which ``score`` is better.
        config_defaults: what a field of ``config`` missing from an older run's stored
            config reads as when it is resumed (default: the dataclass's own defaults; give
            them when ``config`` is a dict).
    """

    def __init__(
        self,
        out: str | os.PathLike,
        *,
        method: str,
        config: Any,
        env_config: Any = None,
        seed: int = 0,
        command: str | None = None,
        restart: bool = False,
        tensorboard: bool | None = None,
        manifest_extra: dict[str, Any] | None = None,
        best_mode: str = "max",
        config_defaults: dict[str, Any] | None = None,
    ) -> None:
        if best_mode not in ("max", "min"):
            raise ValueError(f"best_mode must be 'max' or 'min', got {best_mode!r}")
        self.dir = Path(out)
        self.method = method
        self.seed = int(seed)
        self.command = command if command is not None else shlex.join(sys.argv)
        self.train_config = _as_dict(config)
        self._config_defaults = (
            _default_record(config) if config_defaults is None else _as_dict(config_defaults)
        )
        self.env_config = _as_dict(env_config) if env_config is not None else None
        self.manifest_extra = dict(manifest_extra or {})
        self.best_mode = best_mode
        self.step = 0  #: the learner's counter at the last save/load
        self.env_steps = 0  #: real env steps at the last save/load
        self.best_score: float | None = None
        self.best_step: int | None = None
        self.resumed_from: int | None = None
        self._wall_before = 0.0  # wall time of earlier sessions, s
        self._t0 = time.perf_counter()
        self._loaded = False
        self._loggers: list[Any] | None = None
        self._want_tensorboard = tensorboard
        if restart:
            self._clear()
        self._open()

    # -- folder --------------------------------------------------------------------------
    @property
    def checkpoint_dir(self) -> Path:
        return self.dir / CHECKPOINTS

    @property
    def last_path(self) -> Path:
        return self.checkpoint_dir / LAST

    @property
    def best_path(self) -> Path:
        return self.checkpoint_dir / BEST

    def step_path(self, step: int) -> Path:
        """Where ``save(..., keep_export=True)`` keeps the export of ``step``."""
        return self.checkpoint_dir / f"step_{int(step):09d}.pt"

    @property
    def csv_dir(self) -> Path:
        return self.dir / CSV_DIR / "scalars"

    def config_record(self) -> dict[str, Any]:
        return to_jsonable(
            {
                "format": RUN_FORMAT,
                "method": self.method,
                "seed": self.seed,
                "train_config": self.train_config,
                "env_config": self.env_config,
                "command": self.command,
                "code_version": code_version(),
                "created": _now(),
            }
        )

    def _open(self) -> None:
        config_file = self.dir / CONFIG
        record = self.config_record()
        if config_file.is_file():
            stored = _with_added_fields(_read_json(config_file), self._config_defaults)
            differences = json_differences(
                {k: stored.get(k) for k in COMPARED}, {k: record[k] for k in COMPARED}
            )
            if differences:
                shown = "; ".join(differences[:12])
                more = f" (and {len(differences) - 12} more)" if len(differences) > 12 else ""
                raise RunConfigMismatch(
                    f"run folder {self.dir} holds a run with another config: {shown}{more}. "
                    "Use the same config to resume, another output folder, or restart "
                    "(--restart) to start over here",
                    differences,
                )
            self.created = stored.get("created")
        else:
            if self.dir.exists() and (not self.dir.is_dir() or any(self.dir.iterdir())):
                raise RunFolderError(
                    f"{self.dir} exists and is not a training run folder (no {CONFIG}): "
                    "choose another output folder"
                )
            self.dir.mkdir(parents=True, exist_ok=True)
            atomic_write_json(config_file, record)
            self.created = record["created"]
        self._has_checkpoint = self.last_path.is_file()
        if not self._has_checkpoint:  # curves logged before any checkpoint are lost work
            self._truncate_logs({})
            shutil.rmtree(self.dir / TENSORBOARD_DIR, ignore_errors=True)
        self._session_index: int | None = None
        self._session = {
            "started": _now(),
            "command": self.command,
            "code_version": record["code_version"],
            "resumed_from_step": None,
        }
        self._write_session()

    def _clear(self) -> None:
        for name in OWNED:
            path = self.dir / name
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()

    def _write_session(self) -> None:
        """Record this start of the command in ``sessions.json`` (updated on resume)."""
        path = self.dir / SESSIONS
        sessions = _read_json(path) if path.is_file() else []
        if not isinstance(sessions, list):
            sessions = []
        if self._session_index is None:
            self._session_index = len(sessions)
            sessions.append(self._session)
        else:
            sessions[self._session_index] = self._session
        atomic_write_json(path, sessions)

    # -- checkpoints ---------------------------------------------------------------------
    def load_latest(self, weights_only: bool = True) -> Any:
        """The state passed to the last ``save`` (None on a fresh run), with ``step``,
        ``env_steps`` and the best score restored; every CSV is cut back to the rows logged
        up to that checkpoint.

        ``weights_only`` (default True): tensors, numbers, strings and containers only; a
        learner whose state holds other objects passes False (it reads its own files).
        """
        self._loaded = True
        if not self.last_path.is_file():
            return None
        import torch

        try:
            ckpt = torch.load(self.last_path, map_location="cpu", weights_only=weights_only)
        except Exception as err:  # noqa: BLE001 - torch raises many types for a bad file
            raise RunFolderError(
                f"checkpoint {self.last_path} cannot be read ({type(err).__name__}: {err}); "
                "restart (--restart) to start over"
            ) from None
        if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
            raise RunFolderError(f"checkpoint {self.last_path} is not a {CHECKPOINT_FORMAT} file")
        self._check_manifest(self.last_path, ckpt)
        self.step = int(ckpt["step"])
        self.env_steps = int(ckpt["env_steps"])
        self._wall_before = float(ckpt["wall_time_s"])
        self._t0 = time.perf_counter()
        self.best_score, self.best_step = ckpt["best_score"], ckpt["best_step"]
        self._truncate_logs(ckpt["log_rows"])
        self.resumed_from = self.step
        self._session["resumed_from_step"] = self.step
        self._write_session()
        return ckpt["state"]

    def _check_manifest(self, path: Path, ckpt: dict[str, Any]) -> None:
        """The manifest is written after its checkpoint: one interrupted in between is
        stale; rewrite it from the checkpoint (which is complete: it was renamed into
        place)."""
        try:
            manifest = read_manifest(manifest_path(path))
            if manifest["sha256"] == file_sha256(path):
                return
        except ManifestError:
            pass
        self._write_manifest(path, ckpt["step"], ckpt["env_steps"], ckpt["wall_time_s"], {})

    def save(
        self,
        state: Any,
        step: int,
        env_steps: int,
        *,
        score: float | None = None,
        export: Any = None,
        evaluation: dict[str, Any] | None = None,
        keep_export: bool = False,
    ) -> bool:
        """Write ``state`` as ``checkpoints/last.pt`` (atomically) with its manifest; if
        ``score`` beats the best so far, also ``export`` (default: ``state``) as
        ``checkpoints/best.pt``. Returns whether it was a new best.

        ``state`` is everything resuming needs (models, optimisers, buffers, RNG states,
        counters); ``export`` is what the learner's Policy loads (small: weights and what
        describes them). ``evaluation`` goes into the manifests. ``keep_export`` also writes
        ``export`` as ``checkpoints/step_NNNNNNNNN.pt`` (``step_path``), whatever its score.
        """
        if self._has_checkpoint and not self._loaded:
            raise RunFolderError(
                f"{self.dir} holds a checkpoint: call load_latest() before save() (resume), "
                "or restart"
            )
        self._loaded = True
        wall = self.wall_time_s()
        improved = score is not None and math.isfinite(score) and self._better(score)
        if improved:
            self.best_score, self.best_step = float(score), int(step)
            self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
            atomic_torch_save(state if export is None else export, self.best_path)
            extra = {"score": float(score), "best_mode": self.best_mode}
            self._write_manifest(self.best_path, step, env_steps, wall, evaluation, **extra)
        if keep_export:
            self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
            kept = self.step_path(step)
            atomic_torch_save(state if export is None else export, kept)
            extra = {} if score is None else {"score": float(score)}
            self._write_manifest(kept, step, env_steps, wall, evaluation, **extra)
        ckpt = {
            "format": CHECKPOINT_FORMAT,
            "step": int(step),
            "env_steps": int(env_steps),
            "wall_time_s": wall,
            "best_score": self.best_score,
            "best_step": self.best_step,
            "log_rows": self.log_rows(),
            "state": state,
        }
        self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
        atomic_torch_save(ckpt, self.last_path)
        self._write_manifest(self.last_path, step, env_steps, wall, evaluation)
        self.step, self.env_steps = int(step), int(env_steps)
        self._has_checkpoint = True
        return improved

    def _better(self, score: float) -> bool:
        if self.best_score is None:
            return True
        return score > self.best_score if self.best_mode == "max" else score < self.best_score

    def _write_manifest(self, path, step, env_steps, wall, evaluation, **extra) -> None:
        write_manifest(
            path,
            method=self.method,
            command=self.command,
            seed=self.seed,
            env_config=self.env_config or {},
            env_steps=int(env_steps),
            wall_time_s=wall,
            evaluation=evaluation or {},
            step=int(step),
            train_config=self.train_config,
            run_dir=str(self.dir),
            **self.manifest_extra,
            **extra,
        )

    def wall_time_s(self) -> float:
        """Training wall time over every session of this run, s."""
        return self._wall_before + (time.perf_counter() - self._t0)

    def describe_last(self) -> str:
        """Which checkpoint holds the last good state (for error messages)."""
        if not self.last_path.is_file():
            return "no checkpoint was written yet"
        return f"the last good checkpoint {self.last_path} (step {self.step}) is kept"

    def check_finite(self, losses: dict[str, Any], step: int) -> None:
        """``check_finite`` naming this run's last good checkpoint."""
        check_finite(losses, step, self.describe_last())

    def publish(self, dest: str | os.PathLike, which: str = "best") -> Path:
        """Copy ``best.pt`` (or ``last.pt``) to ``dest`` with a manifest beside it (e.g. a
        shipped ``fa_marl/checkpoints/NAME_v1.pt``); returns ``dest``."""
        src = {"best": self.best_path, "last": self.last_path}[which]
        if not src.is_file():
            raise RunFolderError(f"{src} does not exist: nothing to publish")
        manifest = read_manifest(manifest_path(src))
        dest = Path(dest)
        atomic_write_bytes(dest, src.read_bytes())
        # the same record (the training code version and time stamp included), new name and hash
        fields = {
            k: v for k, v in manifest.items() if k not in ("checkpoint", "sha256", "size_bytes")
        }
        write_manifest(dest, **fields, published_from=str(src))
        return dest

    # -- curves --------------------------------------------------------------------------
    def loggers(self) -> list[Any]:
        """TorchRL's ``CSVLogger`` (and ``TensorboardLogger`` when enabled), created on first
        use."""
        if self._loggers is not None:
            return self._loggers
        if self._has_checkpoint and not self._loaded:
            raise RunFolderError(
                f"{self.dir} holds a checkpoint: call load_latest() before logging (resume), "
                "or restart"
            )
        from torchrl.record.loggers import CSVLogger

        loggers: list[Any] = [CSVLogger(exp_name=CSV_DIR, log_dir=str(self.dir))]
        want = self._want_tensorboard
        if want or want is None:
            if tensorboard_available():
                purge = self.step + 1 if self.resumed_from is not None else None
                loggers.append(_tensorboard_logger(self.dir, purge_step=purge))
            elif want:
                raise RunFolderError(
                    "TensorBoard curves need the tensorboard package (pip install tensorboard); "
                    "pass tensorboard=False to write the CSV curves only"
                )
            else:
                warnings.warn(
                    "the tensorboard package is not installed: this run writes CSV curves only "
                    f"({self.csv_dir}); pip install tensorboard for TensorBoard files",
                    stacklevel=2,
                )
        self._loggers = loggers
        return loggers

    def log(self, step: int, **scalars: float) -> None:
        """Log scalars (``loss=0.1, return_mean=...``) at ``step`` to every logger."""
        for logger in self.loggers():
            for name, value in scalars.items():
                logger.log_scalar(name, float(value), step=int(step))

    def log_rows(self) -> dict[str, int]:
        """Rows per CSV file (relative path) as they are on disk now."""
        if not self.csv_dir.is_dir():
            return {}
        rows = {}
        for path in sorted(self.csv_dir.rglob("*.csv")):
            with open(path, "rb") as fh:
                rows[path.relative_to(self.csv_dir).as_posix()] = sum(1 for _ in fh)
        return rows

    def _truncate_logs(self, rows: dict[str, int]) -> None:
        """Cut every CSV to ``rows`` lines (files absent from ``rows`` are removed)."""
        if self._loggers is not None:
            raise RunFolderError("the curves were written to before the checkpoint was loaded")
        if not self.csv_dir.is_dir():
            return
        for path in sorted(self.csv_dir.rglob("*.csv")):
            keep = rows.get(path.relative_to(self.csv_dir).as_posix(), 0)
            if keep == 0:
                path.unlink()
                continue
            with open(path, "rb") as fh:
                lines = fh.readlines()
            if len(lines) > keep:
                atomic_write_bytes(path, b"".join(lines[:keep]))

    def close(self) -> None:
        """Flush and close the loggers' files."""
        for logger in self._loggers or []:
            experiment = getattr(logger, "experiment", None)
            for fh in getattr(experiment, "files", {}).values():
                fh.close()
            if hasattr(experiment, "close"):
                experiment.close()
        self._loggers = None

    def __enter__(self) -> TrainingRun:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _tensorboard_logger(run_dir: Path, purge_step: int | None):
    """TorchRL's ``TensorboardLogger`` whose writer drops events after ``purge_step`` - 1
    left by an interrupted session (``SummaryWriter(purge_step=...)``)."""
    from torchrl.record.loggers import TensorboardLogger

    class ResumingTensorboardLogger(TensorboardLogger):
        def _create_experiment(self):
            from torch.utils.tensorboard import SummaryWriter

            return SummaryWriter(
                log_dir=os.path.join(self.log_dir, self.exp_name), purge_step=purge_step
            )

    return ResumingTensorboardLogger(exp_name=TENSORBOARD_DIR, log_dir=str(run_dir))


def _as_dict(obj: Any) -> dict[str, Any]:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(obj.to_dict() if hasattr(obj, "to_dict") else dataclasses.asdict(obj))
    if hasattr(obj, "to_dict"):
        return to_jsonable(obj.to_dict())
    if isinstance(obj, dict):
        return to_jsonable(obj)
    raise TypeError(f"a config must be a dataclass or a dict, got {type(obj).__name__}")


def _default_record(config: Any) -> dict[str, Any]:
    """A dataclass config's class defaults as ``_as_dict`` stores a config (the same keys and
    value forms); empty where the class has no all-default instance."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        return {}
    try:
        return _as_dict(type(config)())
    except (TypeError, ValueError):  # a field without a default, or defaults it refuses
        return {}


def _with_added_fields(stored: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    """A run's stored record whose ``train_config`` lacks a field the config class has now
    reads it at its default: a field is added with the default that keeps the old
    behaviour, so that is what the run used (resuming an older run needs no restart; a
    non-default value now still differs)."""
    train_config = stored.get("train_config")
    if not isinstance(train_config, dict):
        return stored
    added = {k: v for k, v in defaults.items() if k not in train_config}
    return {**stored, "train_config": {**train_config, **added}}


def json_differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted keys where two JSON trees differ, with both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in old:
                out.append(f"{name}: absent in the run, {new[key]!r} now")
            elif key not in new:
                out.append(f"{name}: {old[key]!r} in the run, absent now")
            else:
                out += json_differences(old[key], new[key], name)
        return out
    if old != new:
        return [f"{prefix}: {old!r} in the run, {new!r} now"]
    return []


def _read_json(path: Path) -> Any:
    import json

    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise RunFolderError(f"{path} cannot be read: {err}") from None


def _now() -> str:
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")
