"""sdgdepth: dense metric depth from rectified stereo images and sparse LiDAR (SDG-Depth).

The packages are layered (core, platform, domain, methods, applications, interface, entry): a module
imports only from its own package and from lower layers. The table is in ``docs/architecture.md``
and ``tests/meta/test_layering.py`` enforces it.

Importing the package changes no process-wide setting; the ``sdgdepth`` command does
(:func:`sdgdepth_cli.runtime.heap.prefer_huge_pages`, OpenCV's log level).
"""

__version__ = "0.1.0"
