"""How a command's job reports its progress, one protocol for them all.

``prepare``, ``infer``, ``score``, ``synth``, ``train`` and ``adapt`` each do counted work in stages
(frames prepared, frames inferred, steps trained) and have lines to tell the user (a frame failed,
an epoch's scores). The command line shows them on its progress bar
(:class:`sdgdepth_cli.cli.progress.ProgressObserver`); the Python API, ``--json`` and tests pass
:data:`SILENT`.
"""

from __future__ import annotations

from typing import Protocol


class Observer(Protocol):
    """Receives a job's progress."""

    def stage(self, name: str, total: int | None = None, done: int = 0) -> None:
        """A stage of ``total`` items (None: not known yet) is under way, ``done`` of them already
        done; called again for the same stage, it sets its total and count anew."""

    def advance(self, items: int = 1, **status: str) -> None:
        """``items`` more items of the current stage are done; ``status``: values shown beside it
        (a training step's loss and learning rate)."""

    def say(self, line: str) -> None:
        """A line for the user: a failed frame, a warning, an epoch's scores."""


class Silent:
    """An :class:`Observer` that shows nothing."""

    def stage(self, name: str, total: int | None = None, done: int = 0) -> None:
        pass

    def advance(self, items: int = 1, **status: str) -> None:
        pass

    def say(self, line: str) -> None:
        pass


SILENT = Silent()
