"""Config resolution from command-line arguments (``--set``, ``--floor``, ``--seed``, ...),
shared by every command that runs a config."""

from __future__ import annotations

import argparse

import yaml

from flatfloor.core.errors import ConfigError


def parse_set(items: list[str]) -> dict:
    """``--set section.key=value`` pairs (values parsed as YAML) into nested overrides."""
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected section.key=value, e.g. --set controller.rate_hz=20")
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = yaml.safe_load(value)
    return out


def config_from_args(args: argparse.Namespace) -> dict:
    """The resolved run config of ``flatfloor run``'s arguments (scenario, preset,
    --floor, --seed, --plant, --set)."""
    from flatfloor.experiments import resolve_config

    overrides = parse_set(args.set)
    if args.floor is not None:
        overrides["floor"] = args.floor
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.plant is not None:
        overrides.setdefault("plant", {})["backend"] = args.plant
    return resolve_config(args.scenario, preset=args.preset, overrides=overrides)
