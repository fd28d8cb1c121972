"""What the commands share beside their options: this process's place under torchrun, the lock
of a run's output folder, and the progress display of a training run (``train``, ``adapt``)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from sdgdepth_cli.core.errors import InputError

if TYPE_CHECKING:
    from sdgdepth_cli.core.observer import Observer
    from sdgdepth_cli.runtime.launch import LaunchContext

TRAINING_COLUMNS = ("loss {task.fields[loss]}  lr {task.fields[lr]}  skipped {task.fields[skipped]}",)
"""The progress bar's columns of a training step's status (the loop's ``advance`` fields)."""
TRAINING_FIELDS = {"loss": "-", "lr": "-", "skipped": "0"}


def launch_context() -> LaunchContext:
    """This process's place under torchrun (alone: process 0 of 1)."""
    from sdgdepth_cli.runtime.launch import LaunchContext

    try:
        return LaunchContext.from_env()
    except ValueError as exc:
        raise InputError(None, f"torchrun environment: {exc}") from None


def out_lock(out: Path) -> AbstractContextManager[Path]:
    """The lock of a training run's ``--out`` (:mod:`~sdgdepth_cli.io.folder_lock`), so that a second
    run into it fails at once; under torchrun each process of the run holds its own part of it."""
    from sdgdepth_cli.io.folder_lock import folder_lock

    launch = launch_context()
    return folder_lock(out, None if launch.world_size == 1 else f"process {launch.rank} of {launch.world_size}")


@contextmanager
def training_observer(as_json: bool) -> Iterator[Observer]:
    """The observer of ``train`` and ``adapt``: the progress bar with the step's loss, learning rate
    and skipped steps, and a line per epoch; with ``--json``, silent."""
    from sdgdepth_cli.cli.progress import DeferredProgress, ProgressObserver
    from sdgdepth_cli.core.observer import SILENT

    if as_json:
        yield SILENT
        return
    with DeferredProgress("steps", columns=TRAINING_COLUMNS) as display:
        yield ProgressObserver(display, TRAINING_FIELDS)
