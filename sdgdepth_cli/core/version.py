"""The package's version, and whether a version another sdgdepth recorded is newer than it.

Our versions are plain release numbers (``0.1.0``), so they compare as tuples of integers; the
``packaging`` library would parse the whole PEP 440 grammar, which a dependency of its own is not
worth here. A suffix after the numbers (``0.2.0rc1``) is ignored, and text with no release number
compares as not newer.
"""

from __future__ import annotations

import re

__version__ = "0.1.0"
"""This sdgdepth's version (``pyproject.toml`` gives the same)."""
WRITER_PREFIX = "sdgdepth "
"""How a checkpoint names its writer: ``"sdgdepth 0.1.0"``."""
_RELEASE = re.compile(r"(\d+(?:\.\d+)*)")


def release(version: str) -> tuple[int, ...]:
    """The release numbers of ``version``: ``"0.10.2rc1"`` -> ``(0, 10, 2)``; ``()`` for none.

    >>> release("0.10.2rc1"), release("sdgdepth 1.2"), release("unknown")
    ((0, 10, 2), (1, 2), ())
    """
    found = _RELEASE.search(version)
    return tuple(int(part) for part in found.group(1).split(".")) if found else ()


def newer_than_this(version: str) -> bool:
    """Whether ``version`` (a version or a writer's name, ``"sdgdepth 0.2.0"``) is newer than
    this sdgdepth's.

    >>> newer_than_this("sdgdepth 9.0.0"), newer_than_this(__version__), newer_than_this("0.0.9")
    (True, False, False)
    """
    return release(version) > release(__version__)
