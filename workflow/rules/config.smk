# The run's configuration, settled before the stage files are read:
#  1. `--config` overrides get YAML types (Snakemake reads nested values such as
#     `--config 's2={timeout_s: 30}'` with YAML's BaseLoader: every leaf a string);
#  2. the merged config is checked strictly against the schema, so a misspelt
#     key anywhere fails here, at DAG build, naming the key and the closest
#     valid spelling;
#  3. it is written once as JSON under logs/config/, named by its content, and
#     every step reads that file (RUN_CONFIG), so what a step sees is exactly
#     what this run merged, overrides included.
import hashlib
import json
import os
import re
from pathlib import Path

import yaml

from dualmp.config import merge, problems

_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _typed(value):
    """A --config leaf as YAML would read it (YAML 1.1 reads 1e-3 as a string: make it a float)."""
    if isinstance(value, dict):
        return {k: _typed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_typed(v) for v in value]
    if not isinstance(value, str):
        return value
    try:
        out = yaml.safe_load(value)
    except yaml.YAMLError:
        return value
    if isinstance(out, str) and _NUMBER.fullmatch(out):
        return float(out)
    return out if isinstance(out, (bool, int, float, type(None))) else value


def _apply_overrides(cfg, overrides):
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            _apply_overrides(cfg[key], value)
        else:
            cfg[key] = _typed(value)


def _reorder(d, ref):
    """``d`` with its keys in ``ref``'s order, then its other keys in their own order."""
    if not isinstance(d, dict):
        return d
    r = ref if isinstance(ref, dict) else {}
    keys = [k for k in r if k in d] + [k for k in d if k not in r]
    return {k: _reorder(d[k], r.get(k)) for k in keys}


def _file_order():
    """The keys in file order: config/config.yaml, then each overlay's new keys.  Snakemake
    puts a --configfile overlay's keys first when it merges; the order matters (the
    registry's order is the tables' row order)."""
    base = Path(workflow.basedir, "config/config.yaml").resolve()
    ref = {}
    for f in [base] + [Path(p) for p in workflow.configfiles if Path(p).resolve() != base]:
        ref = merge(ref, yaml.safe_load(Path(f).read_text()) or {})
    return ref


_apply_overrides(config, workflow.config_settings.config or {})
_ordered = _reorder(config, _file_order())
config.clear()
config.update(_ordered)
_problems = problems(config)  # dualmp.config: the schema the package ships (workflow/schemas/, linked)
if _problems:
    raise ValueError("dualmp: the config is invalid:\n  " + "\n  ".join(_problems))


class RunConfig:
    """The path of this run's merged config, for `--config {params.config}`.

    A params value, so the shell command names it (and `snakemake --lint` sees
    no outside variable), but not a rerun trigger: Snakemake records only plain
    values (str, numbers, containers) as params, and this object is none of
    them.  The path changes with any config value; what each step reads of it
    is its `reads` param (common.smk), so a change reruns exactly the jobs
    that read it.
    """

    def __init__(self, cfg):
        # keys in the config's own order: the registry's order is the tables' row order
        text = json.dumps(cfg, indent=1) + "\n"
        self.path = Path("logs/config") / f"{hashlib.sha256(text.encode()).hexdigest()[:16]}.json"
        # every Snakemake process (this one, and each cluster job's) writes the same
        # bytes; write-then-rename so a reader never sees half a file
        if not (self.path.is_file() and self.path.read_text() == text):
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}")
            tmp.write_text(text)
            os.replace(tmp, self.path)

    def __str__(self):
        return str(self.path)


RUN_CONFIG = RunConfig(config)
