"""Config of one training run (``fuzzyjax train``, :func:`fuzzyjax.cli.runner.train`): data, split,
fit, checkpoints, output folder and recording. Load with
``fuzzyjax.schema.load_config(TrainConfig, path, overrides)``.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from fuzzyjax.config import FitConfig
from fuzzyjax.force.config import DataConfig
from fuzzyjax.schema import Config, check


@dataclasses.dataclass(frozen=True)
class SplitConfig(Config):
    """Training trials: ``fraction`` of the trials, stratified over the depth levels, drawn from
    ``seed`` (:func:`fuzzyjax.force.data.stratified_split`); the other trials are the test set."""

    section: ClassVar[str] = "split"

    fraction: float = 0.1
    seed: int = 0

    def validate(self) -> None:
        check(0 < self.fraction < 1, "fraction", f"must be in (0, 1), got {self.fraction}")


@dataclasses.dataclass(frozen=True)
class CheckpointConfig(Config):
    section: ClassVar[str] = "checkpoint"

    every: int = 50  # fine-tuning epochs between checkpoints
    keep: int = 3  # newest checkpoints kept

    def validate(self) -> None:
        check(self.every >= 1, "every", f"must be >= 1 (epochs), got {self.every}")
        check(self.keep >= 1, "keep", f"must be >= 1, got {self.keep}")


@dataclasses.dataclass(frozen=True)
class RecordConfig(Config):
    section: ClassVar[str] = "record"

    trials: int = 6  # test trials written to the .rrd, taken in turn from each depth level
    spawn: bool = False  # open the Rerun viewer after writing

    def validate(self) -> None:
        check(self.trials >= 1, "trials", f"must be >= 1, got {self.trials}")


@dataclasses.dataclass(frozen=True)
class TrainConfig(Config):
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

    def validate(self) -> None:
        check(bool(self.output), "output", "must not be empty")
