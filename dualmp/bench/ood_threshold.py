"""`dualmp bench ood`: the MC guard's threshold, chosen on the probe split.

Every base model's OOD profile (stored in its checkpoint at training time) scores
every probe instance of every family.  Per (train family, probe family) the report
lists the 99th percentile and maximum score and the share of instances the guard
would skip at each candidate threshold.  The threshold proposed is the smallest
candidate at which the guard skips at most 1 % of every family's own probe
instances (where its S1 is trusted); eval instances are never looked at.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import write_text

CANDIDATES = (4.0, 6.0, 8.0, 10.0)


def run_ood(a, cfg: dict, log=print) -> None:
    from ..learning.ood import score
    from ..learning.train import load_checkpoint
    from ..scenario import read_instances

    fams = list(a.families or cfg["families"])
    split = a.split or "probe"
    probes = {f: read_instances(Path(a.instances_dir) / f / f"{split}.parquet")[: a.n] for f in fams}
    teachers = a.teachers or ["cbf", "mpc"]
    lines = [f"# OOD scores on the {split} split (first {a.n} instances per family)", "",
             "| teacher | S1 trained on | instances of | q99 | max | " +
             " | ".join(f"skipped at {t:g} %" for t in CANDIDATES) + " |",
             "|---|---|---|---|---|" + "---|" * len(CANDIDATES)]
    own_skip = {c: 0.0 for c in CANDIDATES}  # the largest in-family skip share at each candidate
    for t in teachers:
        for src in fams:
            ck = load_checkpoint(Path(a.models_dir) / src / t / "base.pt")
            if "ood" not in ck:
                raise ValueError(f"{a.models_dir}/{src}/{t}/base.pt stores no OOD profile; retrain it")
            for f in fams:
                s = np.array([score(ck["ood"], sc) for sc in probes[f]])
                q99 = float(np.quantile(s, 0.99))
                if f == src:
                    for c in CANDIDATES:
                        own_skip[c] = max(own_skip[c], float(np.mean(s > c)))
                lines.append(f"| {t} | {src} | {f} | {q99:.1f} | {s.max():.1f} | " +
                             " | ".join(f"{100 * float(np.mean(s > c)):.0f}" for c in CANDIDATES) + " |")
            log(f"ood {t}/{src} scored")
    ok = [c for c in CANDIDATES if own_skip[c] <= 0.01]
    proposal = f"{ok[0]:g}" if ok else "none of the candidates"
    lines += ["", "Largest in-family skip share per candidate: " +
              ", ".join(f"{c:g}: {100 * v:.1f} %" for c, v in own_skip.items()) +
              f". Proposed `ood_threshold` (the smallest candidate skipping <= 1 % in family): {proposal}.", ""]
    write_text(a.out, "\n".join(lines))
    log(f"wrote {a.out}")
