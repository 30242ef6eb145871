# Shared helpers: config-driven wildcards and the config files handed to the CLI.
import json
import re
from pathlib import Path

from dualmp.configurations import S2_PLANNERS, ConfigurationError, cold_partner, registry

FAMILIES = list(config["families"])
SPLITS = ["train", "eval", "probe"]
TEACHERS = dict(S2_PLANNERS)  # teacher wildcard -> the S2 planner that teaches (bootstrap, DAgger)
try:  # the configuration registry, resolved and checked at DAG build
    REGISTRY = registry(config)
except ConfigurationError as exc:
    raise ValueError(f"dualmp: {exc}") from None

# Lint note: the shell commands use CONFIGFILES directly, not through params:,
# on purpose. A params: value is a rerun trigger, and the *names* of the config
# files do not change any result; the config *values* each rule depends on are
# passed as params: (canon(...)) instead, so exactly the affected jobs rerun.
#
# The CLI reads the same config files Snakemake merged (config.yaml first,
# then any --configfile overlay), so each step also runs by hand.
# Snakemake lists --configfile overlays before the Snakefile's own file, so
# put config/config.yaml first to keep the merge order.  Command-line
# `--config key=value` overrides do not reach the CLI: use an overlay file.
_BASE = Path("config/config.yaml").resolve()
_OVERLAYS = [str(p) for p in workflow.configfiles if Path(p).resolve() != _BASE]
CONFIGFILES = " ".join(["config/config.yaml"] + _OVERLAYS)
if workflow.config_settings.config:
    raise ValueError(
        "dualmp: `--config key=value` overrides are not passed to the pipeline steps; "
        "put them in an overlay file and use `--configfile FILE` instead"
    )


wildcard_constraints:
    family="|".join(FAMILIES),
    split="|".join(SPLITS),


def canon(obj):
    """Canonical JSON of a config section, used as a params rerun trigger."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def model_path(family, teacher, round_):
    """The S1 checkpoint after DAgger round `round_` (0: the bootstrap base model)."""
    stage = "base" if round_ == 0 else f"dagger{round_}"
    return f"data/models/{family}/{teacher}/{stage}.pt"


def s1_model(w):
    """The S1 checkpoint a configuration evaluates (its registry entry's teacher and stage)."""
    path = REGISTRY[w.planner].model_path(w.family)
    return [] if path is None else [path]
