"""Train an S1 base model on a demonstration file and benchmark NN on eval instances.

    python -m dualmp.learning.bench --family LS --demos data/demos/LS/cbf.parquet \
        --instances data/instances --n-eval 100 --out benchmarks/s1/LS_cbf

Writes {out}.pt (checkpoint), {out}_log.csv (per-epoch losses), {out}_eval.csv
(per instance) and prints one summary line.  Timings depend on the machine load.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import pandas as pd

from dualmp.torch_setup import single_thread


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", required=True)
    ap.add_argument("--demos", required=True)
    ap.add_argument("--instances", default="data/instances")
    ap.add_argument("--n-eval", type=int, default=100)
    ap.add_argument("--cfg", default="{}", help="JSON training options (train.DEFAULT_TRAIN_CONFIG keys)")
    ap.add_argument("--no-escape", action="store_true", help="the paper's filter tiers only")
    ap.add_argument("--model", default=None, help="skip training: benchmark this checkpoint")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    single_thread()
    from dualmp.learning.train import load_checkpoint, save_checkpoint, train_model
    from dualmp.planners.neural import NeuralPlanner, bench_nn
    from dualmp.planners.s1_options import S1Options
    from dualmp.scenario import read_instances

    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    inst = Path(a.instances) / a.family
    train_s = float("nan")
    if a.model:
        ck = load_checkpoint(a.model)
    else:
        demos = pd.read_parquet(a.demos)
        scs = {s.instance_id: s for s in read_instances(inst / "train.parquet")}
        t = time.perf_counter()
        ck = train_model(demos, scs, json.loads(a.cfg), log_csv=f"{out}_log.csv")
        train_s = time.perf_counter() - t
        save_checkpoint(ck, f"{out}.pt")
    # the bare policy under the filter: no terminal capture, the config's other options
    planner = NeuralPlanner(ck, S1Options.from_config(capture_radius=0.0, escape=not a.no_escape))
    ev = read_instances(inst / "eval.parquet")[: a.n_eval]
    planner.plan(read_instances(inst / "train.parquet")[0])  # warm-up: first torch calls
    df = bench_nn(planner, ev)
    df.to_csv(f"{out}_eval.csv", index=False)
    info = ck["info"]
    print(f"{a.family}: train {train_s:.1f} s (rows {info['train_rows']}+{info['val_rows']}, best epoch "
          f"{info['best_epoch']}) | NN success {100 * df.success.mean():.1f} % of {len(df)}, "
          f"mean {df.runtime_ms.mean():.1f} ms (cpu {df.cpu_ms.mean():.1f}), p90 {df.runtime_ms.quantile(0.9):.1f} ms, "
          f"steps {df.steps.mean():.0f}, status {df.status.value_counts().to_dict()}")


if __name__ == "__main__":
    main()
