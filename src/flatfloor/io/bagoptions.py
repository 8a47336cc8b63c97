"""The ``bag`` section of a run config: whether a run writes its ROS 2 bag, and the
epoch its bag time starts at.

    bag:
      enabled: true     # false (or --no-bag): no RUN_DIR/bag
      epoch: start      # start: the run's wall-clock start; zero: sim time as is
                        # (1970 in tools that show dates); or an integer, ns since 1970

Messages keep their sim-time header stamps (``/clock`` runs from the plan's start);
only the bag's record times are shifted by the epoch, so ``ros2 bag info`` shows
when the run was made.
"""

from __future__ import annotations

from dataclasses import dataclass

from flatfloor.core.errors import ConfigError
from flatfloor.core.options import section_config

__all__ = ["BagOptions"]


@dataclass(frozen=True)
class BagOptions:
    """Options of a run's bag.

    Attributes
    ----------
    enabled : bool
        Write ``RUN_DIR/bag``.
    epoch : "start", "zero" or int
        Bag time of sim time 0: the run's wall-clock start, 0, or this many ns since
        1970.
    """

    enabled: bool = True
    epoch: str | int = "start"

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"bag.enabled must be true or false, got {self.enabled!r}")
        ok_int = isinstance(self.epoch, int) and not isinstance(self.epoch, bool) and self.epoch >= 0
        if not ok_int and self.epoch not in ("start", "zero"):
            raise ConfigError(f"bag.epoch must be 'start', 'zero' or a non-negative integer (ns), got {self.epoch!r}")

    @classmethod
    def from_config(cls, config: dict) -> BagOptions:
        """The ``bag`` section of a resolved run config (defaults where not given)."""
        return section_config(cls, config, "bag")

    def epoch_ns(self, started_unix_ns: int | None) -> int:
        """Bag time (ns) of sim time 0, given the run's wall-clock start (ns since 1970,
        None if unknown: then 0)."""
        if self.epoch == "zero":
            return 0
        if self.epoch == "start":
            return int(started_unix_ns or 0)
        return int(self.epoch)
