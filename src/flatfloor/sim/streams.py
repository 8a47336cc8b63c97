"""One random stream per component of a run, split from the run's seed.

Every component that draws random numbers (the plant's thrust noise, each sensor) gets
its own :class:`numpy.random.Generator`, the child of the run's
:class:`numpy.random.SeedSequence` at a fixed spawn index. The index comes from a
table of stable names (:data:`STREAM_INDEX`), never from the order components are
built in, so turning one component's noise on or adding a new component leaves every
other component's draws unchanged; the same seed gives the same draws, bit for bit.

New components append a name with the next free index; existing entries never change.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from flatfloor.core.errors import ConfigError

__all__ = ["STREAM_INDEX", "RandomStreams", "NormalBlocks", "UniformBlocks"]

#: Stable spawn index per component name. Append only: changing an entry changes runs.
STREAM_INDEX: dict[str, int] = {
    "plant": 0,  # per-pulse thrust noise
    "mocap": 1,  # motion-capture pose and velocity noise
    "encoder": 2,  # wheel-speed noise
    "imu": 3,  # gyro and accelerometer biases and noise
    "reality": 4,  # the true platform drawn from a reality spec (of RandomStreams(reality.seed), not the run's)
    "faults": 5,  # reserved: injected faults
    "mocap_gaps": 6,  # motion-capture dropouts and outliers (a drawn reality's)
}


class RandomStreams:
    """Named child generators of one run seed.

    Parameters
    ----------
    seed : int or numpy.random.SeedSequence
        The run's seed (``config["seed"]``) or a seed sequence to split.

    Examples
    --------
    >>> streams = RandomStreams(7)
    >>> a = streams.generator("mocap").standard_normal()
    >>> b = RandomStreams(7).generator("mocap").standard_normal()
    >>> a == b
    True
    """

    def __init__(self, seed: int | np.random.SeedSequence) -> None:
        self.root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
        self._generators: dict[str, np.random.Generator] = {}

    @classmethod
    def from_generator(cls, rng: np.random.Generator) -> RandomStreams:
        """Streams split from the seed sequence a generator was made from
        (``default_rng(s)`` gives the same streams as ``RandomStreams(s)``)."""
        seed_seq = rng.bit_generator.seed_seq
        if not isinstance(seed_seq, np.random.SeedSequence):
            raise ConfigError("random streams need a generator made from a seed (numpy.random.default_rng(seed))")
        return cls(seed_seq)

    def seed_sequence(self, name: str) -> np.random.SeedSequence:
        """The child seed sequence of component ``name`` (what ``root.spawn`` gives at its index)."""
        if name not in STREAM_INDEX:
            raise ConfigError(f"no random stream named {name!r}; known: {sorted(STREAM_INDEX)} "
                              "(add a new name to flatfloor.sim.streams.STREAM_INDEX with the next free index)")
        root = self.root
        return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, STREAM_INDEX[name]),
                                      pool_size=root.pool_size)

    def generator(self, name: str) -> np.random.Generator:
        """The generator of component ``name``; the same object on every call, so a
        component and its caller share one stream position."""
        if name not in self._generators:
            self._generators[name] = np.random.default_rng(self.seed_sequence(name))
        return self._generators[name]


class NormalBlocks:
    """Scaled standard normals of one stream, ``width`` per sample, drawn a block of
    samples at a time (one generator call per block instead of one per sample).

    Sample ``k`` (:meth:`next`) is bit for bit ``rng.standard_normal(width) * scale``
    of the ``k``-th per-sample draw: a Generator fills an array in order, so a block is
    the samples drawn one after another. Drawing in blocks changes no run, only its
    cost, as long as ``rng`` is this consumer's own stream (:class:`RandomStreams`);
    another consumer of the same generator would see it advanced by a whole block.

    Parameters
    ----------
    rng : numpy.random.Generator
    scale : float or (width,) array
        Multiplies each sample (per entry).
    block : int
        Samples drawn per generator call.
    """

    def __init__(self, rng: np.random.Generator, scale: float | np.ndarray, block: int = 256) -> None:
        self.rng = rng
        self.scale = np.atleast_1d(np.asarray(scale, dtype=float)).copy()
        self.block = int(block)
        if self.block < 1:
            raise ValueError(f"block must be at least 1 sample, got {block}")
        self._rows = np.empty((0, self.scale.size))
        self._next = 0

    def next(self) -> np.ndarray:
        """The next sample (width,): a row of the current block (do not write to it)."""
        k = self._next
        if k == len(self._rows):
            self._draw()
            k = 0
        self._next = k + 1
        return self._rows[k]

    def _draw(self) -> None:
        """The next block from the stream (scaled), none of it handed out yet."""
        self._rows = self.rng.standard_normal((self.block, self.scale.size)) * self.scale
        self._next = 0

    @property
    def unread(self) -> int:
        """Samples of the current block not handed out yet (0: the next one starts a block)."""
        return len(self._rows) - self._next

    def claim(self) -> np.ndarray:
        """Every sample not handed out yet of the current block (a new block's when none
        is left), (n, width), marked handed out: for a consumer that reads them in order
        itself, e.g. the sensor suite's one-call frame (:mod:`flatfloor.sim.sensors.frame`).
        The next :meth:`next` starts the following block. Do not write to the rows."""
        if self._next == len(self._rows):
            self._draw()
        rows = self._rows[self._next:]
        self._next = len(self._rows)
        return rows


class UniformBlocks:
    """Uniforms on [0, 1) of one stream, ``width`` per sample, drawn a block of samples
    at a time, for a consumer that now and then draws something else from the same
    stream (:meth:`standard_normal`).

    Sample ``k`` (:meth:`next`) is bit for bit ``rng.random(width)`` of the ``k``-th
    per-sample call, and :meth:`standard_normal` gives what ``rng.standard_normal``
    would give right after the samples handed out so far: it rewinds the stream to the
    block's start and advances it by the draws handed out (a uniform double is one
    64-bit draw), then the blocks go on after the normals. That needs a bit generator
    with ``advance`` (PCG64, the one :class:`RandomStreams` makes; Philox); any other
    is drawn from one sample at a time, the same numbers at the per-sample cost.

    Parameters
    ----------
    rng : numpy.random.Generator
    width : int
        Uniforms per sample.
    block : int
        Samples drawn per generator call.
    """

    def __init__(self, rng: np.random.Generator, width: int, block: int = 256) -> None:
        self.rng = rng
        self.width = int(width)
        if int(block) < 1:
            raise ValueError(f"block must be at least 1 sample, got {block}")
        self.block = int(block) if hasattr(rng.bit_generator, "advance") else 1
        self._rows: list[list[float]] = []
        self._next = 0
        self._start: Mapping[str, Any] | None = None  # the bit generator's state at the block's start

    def next(self) -> list[float]:
        """The next sample: ``width`` Python floats (do not write to the list)."""
        k = self._next
        if k == len(self._rows):
            bits = self.rng.bit_generator
            self._start = bits.state if self.block > 1 else None
            self._rows = self.rng.random((self.block, self.width)).tolist()
            k = 0
        self._next = k + 1
        return self._rows[k]

    def standard_normal(self, size: int) -> np.ndarray:
        """``size`` standard normals from the stream where the per-sample draws would have
        left it; the next sample's uniforms come after them."""
        if self._start is not None and self._next < len(self._rows):  # part of the block is unused: rewind
            bits = self.rng.bit_generator
            bits.state = self._start
            bits.advance(self._next * self.width)  # type: ignore[attr-defined]
        self._rows, self._next, self._start = [], 0, None
        return self.rng.standard_normal(size)
