"""Named slots in a flat float64 array: the layouts of the run-time inputs P and the work array W.

A plan (:mod:`mobman.fast.loopgen`) lays out P, the generated glue (:mod:`mobman.fast.glue`)
lays out W; both hand slices of them to the laws by these offsets.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Layout"]


class Layout:
    """Named slots in a flat float64 array."""

    def __init__(self) -> None:
        self.slots: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.size = 0

    def add(self, name: str, *shape: int) -> int:
        """Append a slot of the given shape (a scalar without one); its offset."""
        n = int(np.prod(shape)) if shape else 1
        self.slots[name] = (self.size, tuple(shape) if shape else (1,))
        self.size += n
        return self.slots[name][0]

    def off(self, name: str) -> int:
        """Offset of a slot."""
        return self.slots[name][0]

    def to_dict(self) -> dict:
        """JSON-ready: size and slots."""
        return {"size": self.size, "slots": {k: [o, list(s)] for k, (o, s) in self.slots.items()}}
