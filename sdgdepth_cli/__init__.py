"""sdgdepth: dense metric depth from rectified stereo images and sparse LiDAR (SDG-Depth).

The packages are layered (core, platform, records, domain, applications, interface, entry): a module
imports only from its own package and from lower layers. The table is in ``docs/architecture.md``
and ``tests/test_layering.py`` enforces it.

Importing the package asks PyTorch's CPU allocator for transparent huge pages on its blocks of
2 MB and more (``THP_MEM_ALLOC_ENABLE=1``, read at the first such block), unless the environment
already sets that variable. A forward pass allocates gigabytes of fresh activations, and on Linux
each new 4 KiB page costs a fault: a fresh 94 MB volume took 43 ms to fill against 7 ms for a
reused one, and 10-25 ms in huge pages (AVX2 CPU). ``guided`` ran a 384x1280 frame in 0.556-0.590
s with them against 0.598-0.601 s without; for ``official`` the machine's drift between runs was
larger than the effect (``benchmarks/README.md``). ``THP_MEM_ALLOC_ENABLE=0`` turns it off.
"""

import os

os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")

__version__ = "0.1.0"
