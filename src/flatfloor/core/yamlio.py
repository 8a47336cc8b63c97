"""The one YAML reader of the package: safe loading, YAML 1.2 floats, errors that name the file.

PyYAML resolves plain scalars by YAML 1.1, where ``1e-3`` and ``8e-1`` (no dot) are
strings, so ``--set modulator.threshold=8e-1`` would hand a string to a float option.
:class:`Loader` adds the YAML 1.2 float rule (``[-+]?(digits[.digits]|.digits)([eE][-+]?digits)?``),
so such numbers are floats wherever the package reads YAML (config, presets,
scenarios, platforms, floors, waypoints, launch files, run folders).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from flatfloor.core.errors import ConfigError

__all__ = ["Loader", "safe_load", "load_yaml", "read_yaml", "parse_value"]


try:  # libyaml's parser when PyYAML is built with it (about 10x faster)
    from yaml import CSafeLoader as _SafeLoader
except ImportError:  # pragma: no cover - PyYAML without libyaml
    from yaml import SafeLoader as _SafeLoader


class Loader(_SafeLoader):
    """``yaml.SafeLoader`` that also reads exponent floats without a dot (``1e-3``)."""


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)(?:[eE][-+]?[0-9]+)$"),
    list("-+0123456789."),
)


def safe_load(text: str) -> Any:
    """``yaml.safe_load`` with YAML 1.2 floats (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - Loader is a (C)SafeLoader


def load_yaml(text: str, where: str = "YAML") -> Any:
    """Parse YAML ``text``; ``where`` names the source in the error (a ConfigError)."""
    try:
        return safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML ({exc})") from exc


def read_yaml(path: str | Path, what: str = "YAML") -> Any:
    """Read and parse the YAML file ``path``; ``what`` names it in errors ("preset",
    "platform", ...). A missing, unreadable or binary (non-UTF-8) file, or bad YAML,
    is a ConfigError naming the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} file {path}: not a text (UTF-8) YAML file ({exc.reason} at byte "
                          f"{exc.start}); give a YAML file") from exc
    except OSError as exc:
        raise ConfigError(f"{what} file {path}: cannot be read ({exc.strerror})") from exc
    return load_yaml(text, f"{what} file {path}")


def parse_value(text: str) -> Any:
    """One value from the command line (``--set key=VALUE``), parsed as YAML."""
    return load_yaml(text, f"value {text!r}")
