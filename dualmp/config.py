"""Loading and validating the workflow config; errors name the offending key."""
from __future__ import annotations

import copy
import json
from importlib import resources
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A config that does not match the schema; the message names the key."""


def schema() -> dict:
    text = resources.files("dualmp").joinpath("schemas/config.schema.yaml").read_text()
    return yaml.safe_load(text)


def merge(base: dict, over: dict) -> dict:
    """Recursive dict update, the way Snakemake merges --configfile overlays."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _key_path(err) -> str:
    path = ".".join(str(p) for p in err.absolute_path)
    if err.validator == "required":
        missing = err.message.split("'")[1] if "'" in err.message else err.message
        return f"{path}.{missing}" if path else missing
    if err.validator == "additionalProperties" and "'" in err.message:
        extra = err.message.split("'")[1]
        return f"{path}.{extra}" if path else extra
    return path or "<top level>"


def validate(cfg: Any, where: str = "config") -> dict:
    """Raise ConfigError naming the first bad key (all problems listed)."""
    import jsonschema

    if not isinstance(cfg, dict):
        raise ConfigError(f"{where}: the config must be a mapping, got {type(cfg).__name__}")
    v = jsonschema.Draft202012Validator(schema())
    errors = sorted(v.iter_errors(cfg), key=lambda e: list(e.absolute_path))
    if errors:
        lines = [f"  key '{_key_path(e)}': {e.message}" for e in errors[:10]]
        raise ConfigError(f"{where} is invalid:\n" + "\n".join(lines))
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
