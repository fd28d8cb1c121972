"""The components of the SDG-Depth network that the paper's ablations (Table 5) switch off.

:class:`Ablation` is held by :class:`~sdgdepth_cli.model.config.ModelConfig`; the ``train``
options, the ablation benchmark's variants and the tests are made from its fields, so a switch is
added here only. This module imports no torch, so that ``sdgdepth --help`` can list the options.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, fields, replace
from typing import Any


def _switch(flag: str, help: str) -> Any:
    """A component switch, on by default; ``flag`` and ``help`` make its ``sdgdepth train`` option."""
    return field(default=True, metadata={"flag": flag, "help": help})


@dataclass(frozen=True)
class Ablation:
    """Which of the paper's components the network has; all of them in every preset."""

    use_propagation: bool = _switch("no-propagation", "Ablation: without deformable propagation (DP).")
    """Deformable propagation (DP) of the hints; off: the raw hints guide the cost volumes."""
    use_confidence_modulation: bool = _switch("no-confidence-modulation",
                                              "Ablation: without confidence-based guidance (CG).")
    """Confidence-based modulation (CG) of the cost volumes by the propagated hints."""
    use_conversion: bool = _switch("no-conversion", "Ablation: without disparity-depth conversion (DDC).")
    """Disparity-depth conversion (DDC); off: depth is focal x baseline / disparity."""
    learned_offsets: bool = _switch("fixed-window", "Ablation: DP with a fixed window instead of learned offsets.")
    """DP samples its window at learned offsets; off: at fixed ones."""

    @property
    def off(self) -> tuple[str, ...]:
        """Names of the switches that are off, in field order."""
        return tuple(name for name in ABLATION_SWITCHES if not getattr(self, name))

    def without(self, names: Iterable[str]) -> Ablation:
        """These switches with ``names`` off too; ValueError naming an unknown one."""
        names = tuple(names)
        unknown = sorted(set(names) - set(ABLATION_SWITCHES))
        if unknown:
            raise ValueError(f"unknown ablation switch(es): {', '.join(unknown)} "
                             f"(known: {', '.join(ABLATION_SWITCHES)})")
        return replace(self, **dict.fromkeys(names, False))


ABLATION_SWITCHES: tuple[str, ...] = tuple(f.name for f in fields(Ablation))
"""The switch names, in field order."""
