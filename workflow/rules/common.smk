# Shared helpers: config-driven wildcards and the config files handed to the CLI.
import json
import re
from pathlib import Path

FAMILIES = list(config["families"])
SPLITS = ["train", "eval", "probe"]
TEACHERS = {"cbf": "CBF", "mpc": "MPC"}  # teacher wildcard -> S2 planner name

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
