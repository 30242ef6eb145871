"""The schema rejects bad configs before any work, naming the key."""
from __future__ import annotations

import copy

import pytest
import yaml

from dualmp import config as cfgmod


def test_shipped_configs_validate(paper_cfg, test_cfg):
    assert paper_cfg["splits"]["eval"]["count"] == 500 and paper_cfg["splits"]["probe"]["seed"] == 700
    assert test_cfg["splits"]["eval"]["count"] < 10
    assert test_cfg["family_params"] == paper_cfg["family_params"]


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda c: c["families"].append("XX"), "families.6"),
        (lambda c: c["splits"]["eval"].__setitem__("count", -1), "splits.eval.count"),
        (lambda c: c["robot"].pop("dt"), "robot.dt"),
        (lambda c: c.pop("drift"), "drift"),
        (lambda c: c["family_params"].__setitem__("ZZ", {}), "family_params.ZZ"),
        (lambda c: c["family_params"]["LS"].pop("side"), "family_params.LS.side"),
    ],
)
def test_bad_config_names_the_key(paper_cfg, mutate, key):
    c = copy.deepcopy(paper_cfg)
    mutate(c)
    with pytest.raises(cfgmod.ConfigError, match=f"key '{key}'"):
        cfgmod.validate(c)


def test_overlay_merges_recursively(tmp_path, root):
    over = tmp_path / "o.yaml"
    over.write_text(yaml.safe_dump({"splits": {"eval": {"count": 4, "seed": 8}}}))
    c = cfgmod.load([root / "config/config.yaml", over])
    assert c["splits"]["eval"]["count"] == 4 and c["splits"]["train"]["count"] == 100


def test_unreadable_config_file(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("families: [LS\n")
    with pytest.raises(cfgmod.ConfigError, match="c.yaml is not valid YAML"):
        cfgmod.load(p)
    with pytest.raises(cfgmod.ConfigError, match="does not exist"):
        cfgmod.load(tmp_path / "none.yaml")
