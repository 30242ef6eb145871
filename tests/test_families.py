"""The six generators: determinism, validity, split separation, parameter ranges."""
from __future__ import annotations

import numpy as np
import pytest

from dualmp.families import FAMILIES, GenerationError, generate_instance, generate_split
from dualmp.geometry import min_signed_distance, path_clearance
from dualmp.routing import reference_route


@pytest.mark.parametrize("family", FAMILIES)
def test_instances_are_valid_and_deterministic(family, paper_cfg):
    for i in range(4):
        sc = generate_instance(family, "eval", 8, i, paper_cfg)
        again = generate_instance(family, "eval", 8, i, paper_cfg)
        assert sc.to_row() == again.to_row()
        assert sc.instance_id == f"{family}-eval-{i:04d}"
        ends = np.stack([sc.start, sc.goal])
        assert (min_signed_distance(ends, sc.obstacles) > sc.body_radius).all()
        route = reference_route(sc)
        assert route is not None and np.isclose(route.length, sc.ref_length)
        assert path_clearance(route.points, sc.obstacles).min() >= sc.body_radius - 1e-9
        assert np.linalg.norm(sc.goal - sc.start) <= sc.ref_length + 1e-9
        assert sc.draws >= 1 and np.isfinite(sc.difficulty) and sc.difficulty > 0
        assert sc.drift.regime in paper_cfg["family_params"][family]["regimes"]


@pytest.mark.parametrize("family", FAMILIES)
def test_splits_share_no_layout(family, paper_cfg):
    seen = {}
    for split in ("train", "eval", "probe"):
        seed = paper_cfg["splits"][split]["seed"]
        for i in range(5):
            sc = generate_instance(family, split, seed, i, paper_cfg)
            key = sc.obstacles.round(9).tobytes()
            assert key not in seen, f"{sc.instance_id} repeats {seen.get(key)}"
            seen[key] = sc.instance_id


def test_index_streams_are_independent(paper_cfg):
    """Instance i does not depend on how many instances come before it (sharding)."""
    a = generate_instance("DC", "train", 7, 3, paper_cfg)
    many = generate_split("DC", "train", {**paper_cfg, "splits": {"train": {"count": 4, "seed": 7}}})
    assert many[3].to_row() == a.to_row()


def test_box_families_respect_parameters(paper_cfg):
    for fam in ("LS", "DC"):
        p = paper_cfg["family_params"][fam]
        for i in range(6):
            sc = generate_instance(fam, "train", 7, i, paper_cfg)
            n = len(sc.obstacles)
            assert p["n_boxes"][0] <= n <= p["n_boxes"][1]
            sides = np.concatenate([sc.obstacles[:, 2] - sc.obstacles[:, 0], sc.obstacles[:, 3] - sc.obstacles[:, 1]])
            assert sides.min() >= p["side"][0] - 1e-12 and sides.max() <= p["side"][1] + 1e-12
            assert min_signed_distance(np.stack([sc.start, sc.goal]), sc.obstacles).min() >= p["keep_start_goal"]


def test_slalom_has_ten_rows_and_no_weak_shear(paper_cfg):
    for i in range(5):
        sc = generate_instance("LSM", "eval", 8, i, paper_cfg)
        assert len(sc.obstacles) == 20
        assert sc.drift.regime != "weak_shear"
        assert sc.bounds == (-30.0, 30.0, -30.0, 30.0) and sc.goal_tol == 0.6


def test_unsolvable_layouts_are_redrawn_and_counted(paper_cfg):
    """A goal tolerance region sealed by a wall: no valid layout, a clear error."""
    cfg = {**paper_cfg, "max_draws": 3}
    fp = dict(paper_cfg["family_params"]["BT"], opening=[0.01, 0.02], thickness=[0.4, 0.5], center_x=[0, 0], center_y=[0, 0])
    cfg["family_params"] = {**paper_cfg["family_params"], "BT": fp}
    with pytest.raises(GenerationError, match="no valid layout in 3 draws"):
        generate_instance("BT", "eval", 8, 0, cfg)
