"""Config resolution from command-line arguments, shared by every command that
runs, plans, simulates, sweeps or checks: one set of options (``SCENARIO``,
``--preset``, ``--set``, ``--floor``, ``--seed``, ``--platform``, ``--plant``, ``--reality``,
``--reality-seed``) and one
resolution (:func:`flatfloor.system.config.resolve_config`)."""

from __future__ import annotations

import argparse

from flatfloor.core.errors import ConfigError
from flatfloor.core.yamlio import parse_value

__all__ = ["parse_set", "add_config_arguments", "overrides_from_args", "config_from_args"]


def parse_set(items: list[str]) -> dict:
    """``--set section.key=value`` pairs (values parsed as YAML, ``8e-1`` a float) into
    nested overrides."""
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"--set {item!r}: expected section.key=value, e.g. --set controller.rate_hz=20")
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"--set {item!r}: '{part}' is set to a value by another --set; set its keys instead")
            node = child
        node[parts[-1]] = parse_value(value)
    return out


def add_config_arguments(p: argparse.ArgumentParser, *, seed: bool = True, plant: bool = False) -> None:
    """The config options every command shares (no positional scenario)."""
    p.add_argument("--preset", help="default or paper, or a preset YAML (default: default)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value, e.g. --set controller.rate_hz=20 (repeatable)")
    p.add_argument("--floor", help="flat, default, or a map PNG (default: the scenario's, else default)")
    p.add_argument("--platform", metavar="FILE", help="platform YAML (default: the config's, else the ESA platform)")
    if seed:
        p.add_argument("--seed", type=int, help="seed of the run's generator (default: 0)")
    p.add_argument("--reality", metavar="PRESET|FILE",
                   help="the true platform the plant runs: ideal (the model), hardware (drawn), or a reality YAML "
                        "(default: the config's, else ideal; docs/reality.md)")
    p.add_argument("--reality-seed", type=int, metavar="N",
                   help="seed of the reality's draw, independent of --seed (default: the config's, else 0)")
    if plant:
        from flatfloor.system.config import PLANT_BACKENDS

        p.add_argument("--plant", choices=PLANT_BACKENDS, help="plant backend (default: native)")


def overrides_from_args(args: argparse.Namespace) -> dict:
    """The overrides the shared options give (``--set`` first, the named options win)."""
    overrides = parse_set(getattr(args, "set", None) or [])
    for key in ("floor", "seed", "platform"):
        value = getattr(args, key, None)
        if value is not None:
            overrides[key] = str(value) if key == "platform" else value
    if getattr(args, "plant", None) is not None:
        overrides.setdefault("plant", {})["backend"] = args.plant
    reality, reality_seed = getattr(args, "reality", None), getattr(args, "reality_seed", None)
    if reality is not None or reality_seed is not None:
        section = overrides.get("reality")
        section = {"preset": section} if isinstance(section, str) else dict(section or {})
        if reality is not None:
            section["preset"] = str(reality)
        if reality_seed is not None:
            section["seed"] = reality_seed
        overrides["reality"] = section
    return overrides


def config_from_args(args: argparse.Namespace, scenario: str | None = None) -> dict:
    """The resolved config of a command's arguments: ``scenario`` (else
    ``args.scenario``, else ``circle``), ``--preset`` and the overrides."""
    from flatfloor.system.config import resolve_config

    scenario = scenario or getattr(args, "scenario", None) or "circle"
    return resolve_config(scenario, preset=getattr(args, "preset", None), overrides=overrides_from_args(args))
