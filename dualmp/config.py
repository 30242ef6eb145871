"""Loading and validating the workflow config; errors name the offending key.

The packaged config (``dualmp/defaults/config.yaml``, the repository's
config/config.yaml) and its schema hold every setting's default: a setting
the config lists has its default there, any other its schema ``default``.
``defaults()`` gives both merged, so a planner built from Python without a
config gets the same settings as one built from the shipped config.
"""
from __future__ import annotations

import copy
import functools
import json
from dataclasses import fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import yaml


class ConfigError(ValueError):
    """A config that does not match the schema; the message names the key."""


@functools.cache
def _schema() -> dict:
    text = resources.files("dualmp").joinpath("schemas/config.schema.yaml").read_text()
    return yaml.safe_load(text)


def schema() -> dict:
    return copy.deepcopy(_schema())


def merge(base: dict, over: dict) -> dict:
    """Recursive dict update, the way Snakemake merges --configfile overlays."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _allowed_keys(sub: dict, root: dict) -> list[str]:
    """The property names a (sub)schema allows, following $ref."""
    while "$ref" in sub:
        node = root
        for part in sub["$ref"].lstrip("#/").split("/"):
            node = node[part]
        sub = node
    return sorted(sub.get("properties", {}))


def problems(cfg: dict) -> list[str]:
    """One line per schema violation, naming the key (dotted path) and, for an
    unknown key, its closest valid spelling.  The workflow's DAG-build check
    (workflow/rules/config.smk) calls this too."""
    return _lines(_validator(""), cfg, _schema(), "")


@functools.cache
def _validator(where: str):
    """A validator of the whole config (``where`` empty) or of its section at the dotted
    path ``where`` (the section's schema, with the definitions its $refs point to)."""
    import jsonschema

    node = _node(where)
    return jsonschema.Draft202012Validator(node if not where else {"definitions": _schema()["definitions"], **node})


def _node(where: str) -> dict:
    node = _schema()
    for part in filter(None, where.split(".")):
        node = node["properties"][part]
    return node


def _lines(validator, instance: Any, root: dict, prefix: str) -> list[str]:
    import difflib

    lines = []
    for err in sorted(validator.iter_errors(instance), key=lambda e: [str(p) for p in e.absolute_path]):
        path = ".".join(str(p) for p in ([prefix] if prefix else []) + list(err.absolute_path))
        if err.validator == "additionalProperties":
            allowed = _allowed_keys(err.schema, root)
            for extra in sorted(set(err.instance) - set(allowed)):
                key = f"{path}.{extra}" if path else extra
                near = difflib.get_close_matches(extra, allowed, n=1, cutoff=0.5)
                hint = f"; did you mean '{key[: len(key) - len(extra)]}{near[0]}'?" if near else ""
                lines.append(f"key '{key}' is not a config key{hint} (allowed here: {', '.join(allowed)})")
        elif err.validator == "required":
            missing = err.message.split("'")[1] if "'" in err.message else err.message
            key = f"{path}.{missing}" if path else missing
            lines.append(f"key '{key}' is required")
        else:
            lines.append(f"key '{path or '<top level>'}': {err.message}")
    return lines


def check_section(where: str, values: Mapping) -> None:
    """ValueError naming every key of the section at ``where`` (e.g. ``dual``) whose value
    the schema rejects: the settings dataclasses check their values here, so a value is
    checked by one rule, whether it comes from a config file or from Python."""
    lines = _lines(_validator(where), dict(values), _validator(where).schema, where)
    if lines:
        raise ValueError("; ".join(lines))


def _fill_defaults(cfg: dict, node: dict) -> None:
    """Set the schema's ``default`` of every key ``cfg`` leaves out (in the sections it has)."""
    for key, sub in node.get("properties", {}).items():
        if key not in cfg and "default" in sub:
            cfg[key] = copy.deepcopy(sub["default"])
        elif isinstance(cfg.get(key), dict):
            _fill_defaults(cfg[key], sub)


@functools.cache
def _defaults() -> dict:
    cfg = yaml.safe_load(resources.files("dualmp").joinpath("defaults/config.yaml").read_text())
    _fill_defaults(cfg, _schema())
    return validate(cfg, where="the packaged config (dualmp/defaults/config.yaml)")


def defaults(where: str = "") -> Any:
    """The packaged config with the schema's defaults filled in, or its section at the
    dotted path ``where`` (e.g. ``s1.planner``); a copy, free to change."""
    node = _defaults()
    for part in filter(None, where.split(".")):
        node = node[part]
    return copy.deepcopy(node)


def settings(cls, where: str, *layers: Mapping | None, **overrides: Any):
    """The settings dataclass ``cls`` of the config section ``where``: its defaults
    (``defaults(where)``), then each layer (a config's section, a registry entry's
    overrides) and ``overrides`` over them.  A key that is not a field is named."""
    values = defaults(where)
    for layer in (*layers, overrides):
        check_keys(cls, where, layer or {})
        values.update(copy.deepcopy(dict(layer or {})))
    return cls(**{f.name: values[f.name] for f in fields(cls)})


def check_keys(cls, where: str, values: Mapping) -> None:
    """ValueError naming the first key of ``values`` that is not a field of ``cls``."""
    known = sorted(f.name for f in fields(cls))
    bad = sorted(set(values) - set(known))
    if bad:
        raise ValueError(f"config key '{where}.{bad[0]}' is not a setting of {cls.__name__} "
                         f"(known: {', '.join(known)})")


def validate(cfg: Any, where: str = "config") -> dict:
    """Raise ConfigError naming every bad key (the first ten)."""
    if not isinstance(cfg, dict):
        raise ConfigError(f"{where}: the config must be a mapping, got {type(cfg).__name__}")
    lines = problems(cfg)
    if lines:
        raise ConfigError(f"{where} is invalid:\n" + "\n".join(f"  {line}" for line in lines[:10]))
    return cfg


def load(paths: list[str | Path] | str | Path) -> dict:
    """Load one config file or merge several in order, then validate."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    cfg: dict = {}
    for p in paths:
        p = Path(p)
        try:
            data = yaml.safe_load(p.read_text())
        except FileNotFoundError:
            raise ConfigError(f"config file {p} does not exist") from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"config file {p} is not valid YAML: {exc}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"config file {p} must hold a mapping at the top level")
        cfg = merge(cfg, data)
    return validate(cfg, where=" + ".join(str(p) for p in paths))


def dumps(obj: Any) -> str:
    """Canonical JSON for params: (stable key order, so Snakemake sees real changes only)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))
