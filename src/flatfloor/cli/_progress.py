"""Progress bars for the CLI (tqdm on stderr); the library only calls callbacks."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

from tqdm import tqdm


@contextmanager
def sim_progress(desc: str, total: float) -> Iterator:
    """A bar over simulated seconds; yields the ``progress(sim_s, total_s)`` callback."""
    bar = tqdm(total=round(total, 3), desc=desc, unit="sim s", file=sys.stderr, leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} sim s [{elapsed}<{remaining}]")

    def update(done: float, _total: float) -> None:
        bar.update(round(done, 3) - bar.n)

    try:
        yield update
    finally:
        bar.close()


@contextmanager
def segment_progress(desc: str = "planning") -> Iterator:
    """A bar over plan segments; yields the planner's ``progress(i, n, result)`` callback."""
    bar = tqdm(desc=desc, unit="seg", file=sys.stderr, leave=False)

    def update(i: int, n: int, result) -> None:
        if bar.total != n:
            bar.total = n
        bar.update(i + 1 - bar.n)

    try:
        yield update
    finally:
        bar.close()
