"""Config of one training run (``fuzzyjax train``, :func:`fuzzyjax.runner.train`): data, split,
fit, checkpoints, output folder and recording. Frozen dataclasses validated like
:mod:`fuzzyjax.config` (errors name the key path); load with
``load_config(TrainConfig, path, overrides)``.
"""

from __future__ import annotations

import dataclasses

from .config import DataConfig, FitConfig, _check


@dataclasses.dataclass(frozen=True)
class SplitConfig:
    """Training trials: ``fraction`` of the trials, stratified over the depth levels, drawn from
    ``seed`` (:func:`fuzzyjax.data.stratified_split`); the other trials are the test set."""

    fraction: float = 0.1
    seed: int = 0

    def validate(self, path: str = "split") -> None:
        _check(0 < self.fraction < 1, f"{path}.fraction", f"must be in (0, 1), got {self.fraction}")


@dataclasses.dataclass(frozen=True)
class CheckpointConfig:
    every: int = 50  # fine-tuning epochs between checkpoints
    keep: int = 3  # newest checkpoints kept

    def validate(self, path: str = "checkpoint") -> None:
        _check(self.every >= 1, f"{path}.every", f"must be >= 1 (epochs), got {self.every}")
        _check(self.keep >= 1, f"{path}.keep", f"must be >= 1, got {self.keep}")


@dataclasses.dataclass(frozen=True)
class RecordConfig:
    trials: int = 6  # test trials written to the .rrd, taken in turn from each depth level
    spawn: bool = False  # open the Rerun viewer after writing

    def validate(self, path: str = "record") -> None:
        _check(self.trials >= 1, f"{path}.trials", f"must be >= 1, got {self.trials}")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One run: fit on the training trials, checkpoints in ``output/checkpoints``, the model in
    ``output/model``, test metrics in ``output/metrics.json``. ``seed`` drives every random
    choice of the fit (rule centres, validation samples, minibatches)."""

    data: DataConfig = DataConfig()
    split: SplitConfig = SplitConfig()
    fit: FitConfig = FitConfig()
    seed: int = 0
    checkpoint: CheckpointConfig = CheckpointConfig()
    output: str = "runs/quickstart"
    record: RecordConfig = RecordConfig()

    def validate(self, path: str = "") -> "TrainConfig":
        for name in ("data", "split", "fit", "checkpoint", "record"):
            getattr(self, name).validate(name)
        _check(bool(self.output), "output", "must not be empty")
        return self
