"""Where this process sits in a multi-process launch: ``torchrun`` sets RANK, WORLD_SIZE, LOCAL_RANK.

``infer`` takes its shard and GPU from it, ``train`` its share of every batch.
"""

from __future__ import annotations

import os
from dataclasses import dataclass


@dataclass(frozen=True)
class LaunchContext:
    """Where this process sits in a multi-process launch (``torchrun`` sets the variables)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> LaunchContext:
        """Read ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``; a single process when they are unset."""
        env = dict(os.environ if env is None else env)
        try:
            world = int(env.get("WORLD_SIZE", "1"))
            rank = int(env.get("RANK", "0"))
            local = int(env.get("LOCAL_RANK", str(rank)))
        except ValueError:
            raise ValueError("RANK, WORLD_SIZE and LOCAL_RANK must be integers") from None
        if world < 1 or not 0 <= rank < world:
            raise ValueError(f"RANK={rank} is not within WORLD_SIZE={world}")
        return cls(rank, world, local)

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that reports and writes shared files."""
        return self.rank == 0
