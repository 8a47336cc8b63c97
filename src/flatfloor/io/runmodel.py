"""The platform and floor a run folder was made with, rebuilt from its ``config.yaml``.

``config["platform"]`` holds :meth:`Platform.to_dict` and ``config["floor"]`` a spec
for :meth:`Floor.load` (``"flat"``, ``"default"`` or a map path). When a key is
absent the defaults are used (:meth:`Platform.default`, :meth:`Floor.default`).
"""

from __future__ import annotations

from pathlib import Path

from flatfloor.core.errors import ConfigError
from flatfloor.io.runfolder import RunFolder
from flatfloor.model.floor import Floor
from flatfloor.model.platform import Platform

__all__ = ["run_platform", "run_floor", "floor_spec"]


def run_platform(run: RunFolder) -> Platform:
    """The run's platform: ``config.platform`` as a mapping (:meth:`Platform.to_dict`),
    ``"default"`` or a platform file path; the default platform if absent."""
    data = run.config.get("platform")
    if data is None or data == "default":
        return Platform.default()
    if isinstance(data, str):
        return Platform.load(data)
    return Platform.from_dict(data, source=f"{run.path / 'config.yaml'}: platform")


def floor_spec(run: RunFolder) -> str:
    """The run's floor spec string (``config.floor``), ``"default"`` if absent.

    A mapping is accepted too when it names the map under ``map``, ``spec`` or ``name``.
    """
    spec = run.config.get("floor", "default")
    if isinstance(spec, dict):
        for key in ("map", "spec", "name"):
            if isinstance(spec.get(key), str):
                return spec[key]
        raise ConfigError(
            f"{run.path / 'config.yaml'}: floor must be a spec string ('flat', 'default' or a map path) "
            f"or a mapping with a 'map' key, got {spec!r}"
        )
    if not isinstance(spec, str):
        raise ConfigError(f"{run.path / 'config.yaml'}: floor must be 'flat', 'default' or a map path, got {spec!r}")
    return spec


def run_floor(run: RunFolder) -> Floor:
    """The run's floor; a relative map path is tried as given, then beside the run folder."""
    spec = floor_spec(run)
    if spec not in ("flat", "default"):
        path = Path(spec)
        if not path.is_absolute() and not path.exists() and (run.path / path).exists():
            spec = str(run.path / path)
    return Floor.load(spec)
