"""Episodes in chunks: the unit of work the process pool and the Ray actors are sent."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from itertools import islice


def chunks(it: Iterable, n: int) -> Iterator[list]:
    """Lists of ``n`` consecutive items of ``it`` (the last one shorter), read lazily."""
    it = iter(it)
    while True:
        c = list(islice(it, n))
        if not c:
            return
        yield c
