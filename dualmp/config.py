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
    import difflib

    import jsonschema

    root = schema()
    lines = []
    validator = jsonschema.Draft202012Validator(root)
    for err in sorted(validator.iter_errors(cfg), key=lambda e: [str(p) for p in e.absolute_path]):
        path = ".".join(str(p) for p in err.absolute_path)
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


def validate(cfg: Any, where: str = "config") -> dict:
    """Raise ConfigError naming every bad key (the first ten)."""
    if not isinstance(cfg, dict):
        raise ConfigError(f"{where}: the config must be a mapping, got {type(cfg).__name__}")
    lines = problems(cfg)
    if lines:
        raise ConfigError(f"{where} is invalid:\n" + "\n".join(f"  {line}" for line in lines[:10]))
    return cfg


def load(paths: list[str | Path] | str | Path | dict) -> dict:
    """Load one config file or merge several in order, then validate.  A dict is a
    config loaded already (the CLI's selection of what one subcommand reads,
    dualmp/config_reads.py) and is returned as it is."""
    if isinstance(paths, dict):
        return paths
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
