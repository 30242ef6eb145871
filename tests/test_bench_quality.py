"""`dualmp bench quality`: variant specs resolve to registry configurations with overrides."""
from __future__ import annotations

import pytest

from dualmp.bench.quality_runtime import parse_variant
from dualmp.configurations import registry


def test_variant_specs(paper_cfg):
    reg = registry(paper_cfg)
    v = parse_variant("DMP-MPC", reg)
    assert v.label == "DMP-MPC" and v.conf == reg["DMP-MPC"] and v.s2_name == "MPC"
    v = parse_variant('tau7=DMP-MPC+{"quality_threshold": 0.7, "s1": {"comfort_margin": 0.1}}', reg)
    assert v.label == "tau7" and v.conf.mc.settings["quality_threshold"] == 0.7
    assert v.conf.s1.planner["comfort_margin"] == 0.1 and v.conf.settings_hash != reg["DMP-MPC"].settings_hash
    v = parse_variant('NN+{"s1": {"teacher": "mpc", "stage": "base"}}', reg)
    assert (v.conf.s1.teacher, v.conf.s1.stage, v.s2_name) == ("mpc", "base", "MPC")
    assert v.conf.model_path("LS") == "data/models/LS/mpc/base.pt"
    with pytest.raises(ValueError, match="not a configuration"):
        parse_variant("DMP-XYZ", reg)
    with pytest.raises(ValueError, match="unknown field"):
        parse_variant('DMP-MPC+{"quality_thresholdz": 0.7}', reg)
