"""Does any design of a pole sweep beat the paper's poles on every rollout metric at once?

Runs a hinge-level pole sweep (`sweeps/pareto_*.toml`) and the same config with the paper's poles
(its `[poles]`, `[params]` and `[sampling]` dropped, so every axis takes `PAPER_POLES`), then
counts the completed designs that are strictly better than the paper's poles on all of
`--metrics` (default: completion time, position MSE, orientation MSE, max path deviation: the
paper's metrics and the path that the tuner holds), and lists the designs closest to doing so
(smallest worst ratio to the paper's value). This is the question issue 7's aim asks ("better
than the paper's poles on every reported metric"), put to a dense random sample instead of the
tuner.

    python benchmarks/dominance.py sweeps/pareto_model_free.toml --out results/pareto_model_free \
        --md reports/tune/dominance_model_free.md

Not a test: a few thousand hinge rollouts, ~1-2 min on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path

import jax
import numpy as np

import uavland_jax as ul
from uavland_jax.sweep import load_config, parse, run
from uavland_jax.sweep.storage import read_manifest

METRICS = ("t_complete", "mse_pos", "mse_att", "max_path_dev")


def paper_config(data: dict) -> dict:
    """The sweep's config with the paper's poles and nothing random or free."""
    data = copy.deepcopy(data)
    for key in ("poles", "params", "sampling"):
        data.pop(key, None)
    data["name"] = data["name"] + "-paper-poles"
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--out", required=True, help="results folder (reused if complete)")
    ap.add_argument("--metrics", nargs="+", default=list(METRICS))
    ap.add_argument("--show", type=int, default=6)
    ap.add_argument("--md", default=None, help="also write the report as markdown here")
    args = ap.parse_args()
    config = load_config(args.config)
    data = config.canonical()
    out = Path(args.out)
    t0, ran = time.perf_counter(), False
    for cfg, folder in ((config, out / "sweep"), (parse(paper_config(data), args.config), out / "paper")):
        if not (read_manifest(folder) or {}).get("complete"):
            run(cfg, folder, log=lambda s: None, tty=False)
            ran = True
    timing = f"sweeps run in {time.perf_counter() - t0:.0f} s on {jax.devices()[0].device_kind}" if ran else \
        "stored results reused"
    df, ref = ul.load(out / "sweep"), ul.load(out / "paper")
    if len(ref) != 1 or int(ref["rollout_status"].iloc[0]) != 0:
        raise SystemExit(f"the paper's poles did not complete the scenario: {ref[['rollout_status']]}")
    p = ref.iloc[0]
    done = df[df["rollout_status"] == 0].copy()
    ratios = np.stack([done[k].to_numpy() / float(p[k]) for k in args.metrics])
    done["worst_ratio"] = ratios.max(axis=0)
    dominating = int(np.sum(np.all(ratios < 1.0, axis=0)))
    params = list(data.get("params", {}))
    lines = [f"# Dominance over the paper's poles: `{Path(args.config).name}`", "",
             f"Command: `python benchmarks/dominance.py {args.config} --out {args.out}"
             + (f" --md {args.md}" if args.md else "") + f"` ({timing}).", "",
             f"- Designs: {len(df)} ({data['sampling'].get('method', 'uniform')} sampling), "
             f"{len(done)} completed the scenario.",
             "- Paper's poles: " + ", ".join(f"{k} {float(p[k]):.5g}" for k in args.metrics) + ".",
             f"- **Strictly better than the paper's poles on all of {', '.join(args.metrics)}: "
             f"{dominating}.**",
             "- Share better on each metric alone: "
             + ", ".join(f"{k} {float(np.mean(r < 1.0)):.3f}" for k, r in zip(args.metrics, ratios, strict=True)) + ".",
             "", "Closest designs (smallest worst ratio to the paper's value; < 1 would dominate):", "",
             "| " + " | ".join(params + list(args.metrics) + ["worst ratio"]) + " |",
             "| " + " | ".join(["---"] * (len(params) + len(args.metrics) + 1)) + " |"]
    shown = params + list(args.metrics) + ["worst_ratio"]
    for _, row in done.sort_values("worst_ratio").head(args.show).iterrows():
        lines.append("| " + " | ".join(f"{float(row[c]):.4g}" for c in shown) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.md:
        Path(args.md).parent.mkdir(parents=True, exist_ok=True)
        Path(args.md).write_text(text)


if __name__ == "__main__":
    main()
