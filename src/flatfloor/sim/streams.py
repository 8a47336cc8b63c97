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

import numpy as np

from flatfloor.core.errors import ConfigError

__all__ = ["STREAM_INDEX", "RandomStreams"]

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
