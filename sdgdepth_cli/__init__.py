"""sdgdepth: dense metric depth from rectified stereo images and sparse LiDAR (SDG-Depth).

The packages are layered (core, platform, domain, methods, applications, interface, entry): a module
imports only from its own package and from lower layers. The table is in ``docs/architecture.md``
and ``tests/meta/test_layering.py`` enforces it.

Importing the package changes no process-wide setting; the ``sdgdepth`` command does
(:func:`sdgdepth_cli.runtime.heap.prefer_huge_pages`, OpenCV's log level). It is light: it offers
``__version__`` and the one-frame API, ``DepthEstimator``
(:mod:`sdgdepth_cli.inference.estimator`), which is imported on first use, so that
``import sdgdepth_cli`` and ``sdgdepth --help`` load no torch.

>>> import sdgdepth_cli
>>> sdgdepth_cli.DepthEstimator.__module__
'sdgdepth_cli.inference.estimator'
"""

from __future__ import annotations

from typing import Any

from sdgdepth_cli.core.version import __version__

__all__ = ["DepthEstimator", "__version__"]


def __getattr__(name: str) -> Any:
    """The names of :data:`__all__` that are imported on first use."""
    if name == "DepthEstimator":
        from sdgdepth_cli.inference.estimator import DepthEstimator

        return DepthEstimator
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
