"""Tuned poles vs the paper's poles vs the best of a random search with the same number of rollouts.

For each controller (and the model its gains are designed on) this tunes the poles with
`uavland_jax.tuning.tune` (Adam, `--starts` starts vmapped, a budget of `--starts` x `--iters`
rollouts; with `--strategy screen` a fraction `--screen-fraction` of it screens the pole box and
the starts are the paper's poles and the best screened points, else start 0 is the paper's poles
and the others are random), runs a random search over the same pole box with as many objective
evaluations as the tuner used, the screen's included (one evaluation = one rollout; the tuner's
refinement also has its adjoint, so a second random search with the tuner's *wall time*,
compilation excluded on both sides, is reported too), and re-evaluates the paper's, the
tuned and the random-search poles in a fresh event-based rollout of the Section IV experiment at
1 kHz (`rollout.rollout`: the paper's completion time, position and orientation MSE), and with
`--mjx-t-max` the paper's and the tuned poles on the full arm system (`arm.run_paper_mjx`).

    python benchmarks/bench_tune.py --starts 4 --iters 40 --horizon 12 --mjx-t-max 25 --out reports/tune/bench_tune.md

Writes a markdown table to `--out` and the same rows as JSON beside it (`.json`).

Plant-grid mode (`--grid N`): N AR.Drone variants (a Sobol' sample of hinge length l in
[0.10, 0.25] m and mass m in [0.40, 0.56] kg) each tune their own poles at once with
`tuning.tune_grid` (plants x starts vmapped, one compile), `--starts` x `--iters` each at the hinge
level, for the first of `--cases`; reported: wall time (compilation included) and warm time, and
the per-plant throughput, plants / wall s. Beside it the same plants tuned one after another with
`tuning.tune` (`--seq-plants` of them, default 3, with `--seq-iters` iterations, default 6): the
per-plant warm time of the later ones (the first compiles), scaled by iters / seq-iters to the
full iteration count (screen and refinement both grow linearly with it at a fixed screen
fraction) is the extrapolated sequential per-plant time; the ratio is stated as measured on
this device against that extrapolation, or against a sequential baseline from another device's
JSON (`--seq-baseline`, for the GPU run against the 2-core CPU's; `--seq-only` measures the
baseline alone, without the batched run):

    python benchmarks/bench_tune.py --grid 6 --starts 6 --iters 6 --patience 60 --seq-plants 6 --seq-iters 6 \
        --cases decoupling --seq-only --out reports/tune/bench_tune_grid_cpu.md   # 2-core CPU baseline
    python benchmarks/bench_tune.py --grid 1024 --starts 6 --iters 60 --patience 60 --seq-plants 0 \
        --cases decoupling --seq-baseline reports/tune/bench_tune_grid_cpu.json \
        --out reports/tune/bench_tune_grid_gpu.md

`--patience` at least `--iters` turns early stopping off on both sides, so that every plant runs
every iteration and the linear extrapolation holds. The sequential table row states the host's
core count and load average during the sequential runs: on a shared host they are slowed, and
the ratio against them overstated.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time

import jax
import numpy as np

from uavland_jax import Plant, Scenario
from uavland_jax.controllers import PAPER_POLES
from uavland_jax.tuning import (
    Parametrization,
    Problem,
    Scales,
    Schedule,
    TunerSettings,
    Weights,
    evaluate,
    evaluate_hinge,
    evaluate_mjx,
    random_search,
    tune,
)
from uavland_jax.tuning.study import format_poles, poles_json

CASES = {  # name: (controller, model, parametrisation keywords)
    "model_free": ("model_free", "paper", dict(tie_xy=True)),
    "coupled_exact": ("coupled", "exact", dict()),
    "coupled_paper": ("coupled", "paper", dict()),
    "decoupling": ("decoupling", "paper", dict(tie_xy=True, axes=("x", "y", "z"))),
}


def paper_scales(problem: Problem, plant, flown, scenario, args: argparse.Namespace) -> Scales:
    """Scales = the paper poles' own smooth metrics (peak_acc times `--acc-allowance`), so that the
    objective reads "ratio to the paper" (path_dev too: no worse than the paper's path). A metric the
    paper's design makes (near) zero, or a design that fails, keeps the fixed scale (a ratio to ~0
    would be meaningless)."""
    m = evaluate(problem, problem.param.paper_theta(), plant, flown, scenario).metrics
    if bool(np.asarray(m.failed)[0]):
        return Scales()
    fixed = Scales()
    values = {}
    for k in ("t_settle", "mse_pos", "mse_att", "peak_acc", "path_dev"):
        v = float(np.asarray(getattr(m, k))[0]) * (args.acc_allowance if k == "peak_acc" else 1.0)
        values[k] = v if v > 0.05 * getattr(fixed, k) else getattr(fixed, k)
    return dataclasses.replace(fixed, **values)


def run_case(name: str, args: argparse.Namespace) -> list[dict]:
    controller, model, kw = CASES[name]
    plant = Plant.ardrone()
    flown = jax.tree.map(lambda a: a[None], plant)
    scenario = Scenario.default()
    S = scenario.n_setpoints
    param = Parametrization.create(controller, **kw)
    problem = Problem(
        param=param, model=model,
        schedule=Schedule(segment_time=args.horizon / S, dt=args.dt),
        weights=Weights(t_settle=1.0, mse_pos=1.0, mse_att=1.0, peak_acc=args.peak_acc_weight,
                        path_dev=args.path_weight),
        scales=Scales(), combine=args.combine)
    if args.scales == "paper":
        problem = dataclasses.replace(problem, scales=paper_scales(problem, plant, flown, scenario, args))
    settings = TunerSettings(learning_rate=args.lr, iters=args.iters, patience=args.patience, strategy=args.strategy,
                             screen_fraction=args.screen_fraction, screen_sampler=args.screen_sampler)
    key = jax.random.PRNGKey(args.seed)
    k_tune, k_rs, k_rs2 = jax.random.split(key, 3)

    res = tune(problem, plant, flown, scenario, settings, args.starts, k_tune)
    chunk_s: list[float] = []
    rs = random_search(problem, plant, flown, scenario, res.evals, k_rs, timings=chunk_s)
    # random search given the tuner's wall time, compilation excluded on both sides: the tuner's
    # warm time (`TuneResult.warm_s`) against the median warm chunk of the search above (its first
    # chunk may compile; the median, not one chunk, because the 2 CPU cores are shared)
    per_eval = float(np.median(chunk_s[1:] if len(chunk_s) > 1 else chunk_s)) / 16
    n_time = int(min(max(res.evals, res.warm_s / max(per_eval, 1e-9)), args.max_random))
    rs_time = random_search(problem, plant, flown, scenario, n_time, k_rs2) if n_time > res.evals else rs
    paper = param.paper_theta()
    paper_value = float(evaluate(problem, paper, plant, flown, scenario).value)
    paper_poles = {ax: np.asarray(p, complex) for ax, p in PAPER_POLES[controller].items()}
    eval_sc = Scenario.default()
    rows = []
    for label, poles, value, evals, wall in (
        ("paper", paper_poles, paper_value, 0, 0.0),
        ("tuned", res.poles, res.value, res.evals, res.wall_s),
        ("random (same rollouts)", rs.poles, rs.value, res.evals, rs.wall_s),
        ("random (same wall time)", rs_time.poles, rs_time.value, len(rs_time.values), rs_time.wall_s),
    ):
        row = {"case": name, "controller": controller, "model": model, "poles": label, "objective": value,
               "rollouts": int(evals), "wall_s": wall}
        row.update(evaluate_hinge(plant, controller, model, poles, eval_sc, args.eval_dt))
        row["pole_values"] = format_poles(poles)
        row["poles_json"] = poles_json(poles)
        rows.append(row)
    rows[1]["compile_s"] = res.compile_s
    rows[1]["warm_s"] = res.warm_s
    rows[1]["iterations"] = int(res.history["iter"].max()) + 1
    rows[1]["best_start"] = res.start
    rows[1]["screen_evals"] = int(res.screen_values.size)
    rows[1]["screen_best"] = float(np.min(res.screen_values)) if res.screen_values.size else math.nan
    # cost to a target objective: rollouts until 1 % better than the paper poles' objective
    # (the tuner's start 0 is the paper's poles, so the paper's own value would be reached at once),
    # and until the equal-wall-time random search's final best, were first reached; warm seconds pro
    # rata of the rollouts
    for key, target in (("paper", 0.99 * paper_value), ("random", float(rs_time.value))):
        n_tuner = tuner_rollouts_to(res, target)
        n_search = search_rollouts_to(rs_time.values, target)
        rows[1][f"to_{key}_rollouts"] = n_tuner
        rows[1][f"to_{key}_s"] = n_tuner * res.warm_s / max(res.evals, 1)
        rows[3][f"to_{key}_rollouts"] = n_search
        rows[3][f"to_{key}_s"] = n_search * per_eval
    for r in rows:
        r["level"] = "hinge"
    if args.mjx_t_max > 0:  # the full arm system (MJX), paper and tuned poles, one batch
        mjx = evaluate_mjx(plant, controller, model, {"paper": paper_poles, "tuned": res.poles}, eval_sc,
                           args.mjx_t_max)
        for r in mjx.to_dict("records"):
            src = rows[0] if r["poles"] == "paper" else rows[1]
            rows.append({**{k: src[k] for k in ("case", "controller", "model", "poles", "objective", "rollouts",
                                                "wall_s", "pole_values", "poles_json")}, "level": "mjx",
                         **{k: r[k] for k in ("status_name", "t_complete", "mse_pos", "mse_att", "max_path_dev",
                                              "peak_acc", "peak_tilt", "tau_peak")}})
    return rows


def tuner_rollouts_to(res, target: float) -> float:
    """Rollouts the tuner spent until an evaluated design first reached `target` (nan: never).

    The screen's designs count in their sampling order, then each iteration costs one rollout per
    start (`history`: the objective of every start's iterate)."""
    n_screen = int(res.screen_values.size)
    if n_screen:
        hit = np.flatnonzero(np.asarray(res.screen_values) <= target)
        if hit.size:
            return float(hit[0] + 1)
    h = res.history
    per_iter = h.groupby("iter")["value"].min()
    starts = int(h["start"].nunique())
    hit = np.flatnonzero(per_iter.to_numpy() <= target)
    return float(n_screen + (hit[0] + 1) * starts) if hit.size else math.nan


def search_rollouts_to(values, target: float) -> float:
    """Samples a random search drew until one first reached `target` (nan: never)."""
    hit = np.flatnonzero(np.asarray(values) <= target)
    return float(hit[0] + 1) if hit.size else math.nan


def fmt(v, spec):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def table(rows: list[dict], args: argparse.Namespace) -> str:
    dev = jax.devices()[0]
    lines = [
        f"# bench_tune: tuned vs paper vs random search ({dev.platform}: {dev.device_kind})",
        "",
        f"Objective: fixed schedule {args.horizon / 4:.2f} s per set-point, dt {args.dt} s; weights t_settle 1, "
        f"mse_pos 1, mse_att 1, peak_acc {args.peak_acc_weight}, path_dev {args.path_weight} over scales (fixed: "
        f"8 s, 0.02 m^2, 2 deg^2, 5 m/s^2, 4 cm), "
        f"combine {args.combine}, scales {args.scales} (paper: the paper poles' own values, peak_acc x "
        f"{args.acc_allowance}). Tuner: Adam lr {args.lr}, {args.starts} starts, budget {args.starts} x "
        f"{args.iters} rollouts, strategy {args.strategy}"
        + (f" ({args.screen_fraction:g} of the budget on a {args.screen_sampler} screen, the rest refines the paper's "
           "poles and the best screened points)" if args.strategy == "screen" else " (paper's poles + random starts)")
        + f". Metrics: fresh event-based rollout at dt {args.eval_dt} s (1 cm switching), default scenario.",
        "",
        "| case | level | poles | objective | rollouts | wall [s] | status | time [s] | MSE pos [m^2] | "
        "MSE att [deg^2] | max path dev [cm] | peak r_ddot_EE [m/s^2] | peak tilt [deg] | poles |",
        "|" + " --- |" * 14,
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['level']} | {r['poles']} | {fmt(r['objective'], '.4g')} | {r['rollouts']} | "
            f"{fmt(r['wall_s'], '.1f')} | "
            f"{r['status_name']} | {fmt(r['t_complete'], '.2f')} | {fmt(r['mse_pos'], '.4f')} | "
            f"{fmt(r['mse_att'], '.3f')} | {fmt(100 * r['max_path_dev'], '.2f')} | {fmt(r['peak_acc'], '.2f')} | "
            f"{fmt(r['peak_tilt'], '.2f')} | "
            f"{r['pole_values']} |")
    lines += ["", "Objective at equal cost (hinge level): tuned [best screened point] / random search with the same "
              "rollouts / random search with the same warm wall time.", ""]
    for r in rows:
        if r["poles"] == "tuned" and r["level"] == "hinge":
            rs = {q["poles"]: q for q in rows if q["case"] == r["case"] and q["level"] == "hinge"}
            screen = f" [{r['screen_best']:.4g} of {r['screen_evals']}]" if r.get("screen_evals") else ""
            lines.append(f"- {r['case']}: {r['objective']:.4g}{screen} in {r['rollouts']} rollouts, "
                         f"{r['wall_s']:.1f} s ({r['warm_s']:.1f} s warm) / "
                         f"{rs['random (same rollouts)']['objective']:.4g} / "
                         f"{rs['random (same wall time)']['objective']:.4g} "
                         f"({rs['random (same wall time)']['rollouts']} rollouts)")
    cost = [r for r in rows if "to_paper_rollouts" in r]
    if cost:
        lines += ["", "Cost to a target objective (rollouts until a design first reached it; warm seconds pro rata, "
                  "compilation excluded; the search is the equal-wall-time random search, in sampling order):", "",
                  "| case | method | to 0.99 x the paper poles' objective: rollouts | [s] | "
                  "to the equal-wall-time random search's best: rollouts | [s] |", "|" + " --- |" * 6]
        for r in cost:
            lines.append(f"| {r['case']} | {'tuner' if r['poles'] == 'tuned' else 'random search'} | "
                         f"{fmt(r['to_paper_rollouts'], '.0f')} | {fmt(r['to_paper_s'], '.2f')} | "
                         f"{fmt(r['to_random_rollouts'], '.0f')} | {fmt(r['to_random_s'], '.2f')} |")
    return "\n".join(lines) + "\n"


def grid_plants(n: int, seed: int = 0):
    """n AR.Drone variants: a scrambled Sobol' sample of l in [0.10, 0.25] m and m in [0.40, 0.56] kg."""
    from uavland_jax.sweep.sampling import unit_table

    u = unit_table("sobol", n, 2, seed)
    base = Plant.ardrone()
    fields = {f: np.full(n, float(getattr(base, f))) for f in base.__dataclass_fields__}
    fields["l"] = 0.10 + 0.15 * u[:, 0]
    fields["m"] = 0.40 + 0.16 * u[:, 1]
    return Plant(**{k: jax.numpy.asarray(v) for k, v in fields.items()})


def run_grid(args: argparse.Namespace) -> dict:
    """The plant-grid mode (module docstring): one batched run and the sequential baseline."""
    from uavland_jax.tuning import tune_grid

    name = args.cases[0]
    controller, model, kw = CASES[name]
    scenario = Scenario.default()
    param = Parametrization.create(controller, **kw)
    problem = Problem(param=param, model=model,
                      schedule=Schedule(segment_time=args.horizon / scenario.n_setpoints, dt=args.dt),
                      weights=Weights(t_settle=1.0, mse_pos=1.0, mse_att=1.0, peak_acc=args.peak_acc_weight,
                                      path_dev=args.path_weight), scales=Scales(), combine=args.combine)
    settings = TunerSettings(learning_rate=args.lr, iters=args.iters, patience=args.patience, strategy=args.strategy,
                             screen_fraction=args.screen_fraction, screen_sampler=args.screen_sampler)
    key = jax.random.PRNGKey(args.seed)
    plants = grid_plants(args.grid, args.seed)
    flown = jax.tree.map(lambda a: a[:, None], plants)
    from uavland_jax.envelope.runner import machine, source_commit

    host = machine()
    row = {"case": name, "device": jax.devices()[0].device_kind, "platform": jax.devices()[0].platform,
           "date": time.strftime("%Y-%m-%d", time.gmtime()), "commit": source_commit(),
           "host": f"{host['cpu']}, {host['cores']} cores; jax {jax.__version__}",
           "plants": args.grid, "starts": args.starts, "iters": args.iters, "strategy": args.strategy,
           "horizon_s": args.horizon, "dt": args.dt}
    if not args.seq_only:
        res = tune_grid(problem, plants, flown, scenario, settings, args.starts, key)
        jax.block_until_ready(res.theta)
        row.update(grid_wall_s=res.wall_s, grid_compile_s=res.compile_s, grid_warm_s=res.warm_s,
                   grid_iterations=int(res.best_history.shape[0]), grid_evals=int(np.sum(res.evals)),
                   grid_plants_per_s=args.grid / res.wall_s, grid_plants_per_warm_s=args.grid / res.warm_s)
        print(f"grid: {args.grid} plants in {res.wall_s:.1f} s ({res.compile_s:.1f} s compiling)", flush=True)
    if args.seq_plants > 0:
        seq_settings = dataclasses.replace(settings, iters=args.seq_iters)
        times = []
        for g in range(args.seq_plants):
            p = jax.tree.map(lambda a, g=g: a[g], plants)
            t0 = time.perf_counter()
            tune(problem, p, jax.tree.map(lambda a: a[None], p), scenario, seq_settings, args.starts, key)
            times.append(time.perf_counter() - t0)
        warm = float(np.mean(times[1:])) if len(times) > 1 else float("nan")
        per_plant = warm * args.iters / args.seq_iters
        # the host's load during the sequential runs: on a shared CPU it slows them, which the
        # extrapolated sequential figure (and so the ratio against it) would carry
        row["seq_loadavg_1min"] = os.getloadavg()[0]
        row["seq_host_cores"] = len(os.sched_getaffinity(0))  # the cores this process may run on (taskset)
        row.update(seq_plants=args.seq_plants, seq_iters=args.seq_iters, seq_times_s=times,
                   seq_first_s=times[0], seq_warm_per_plant_s=warm, seq_per_plant_s_extrapolated=per_plant,
                   seq_plants_per_s=1.0 / per_plant, seq_device=row["device"])
    elif args.seq_baseline:
        with open(args.seq_baseline) as f:
            base = json.load(f)["grid"]
        row.update({k: base.get(k) for k in ("seq_plants", "seq_iters", "seq_warm_per_plant_s", "seq_first_s",
                                             "seq_loadavg_1min", "seq_host_cores")},
                   seq_per_plant_s_extrapolated=base["seq_warm_per_plant_s"] * args.iters / base["seq_iters"],
                   seq_device=f"{base['device']} ({args.seq_baseline})")
        row["seq_plants_per_s"] = 1.0 / row["seq_per_plant_s_extrapolated"]
    if "seq_plants_per_s" in row and "grid_plants_per_s" in row:
        row["ratio_wall"] = row["grid_plants_per_s"] / row["seq_plants_per_s"]
    return row


def grid_table(row: dict) -> str:
    what = f"{row['plants']} plants tuned at once" if "grid_wall_s" in row else \
        f"the sequential baseline, {row.get('seq_plants')} plants tuned one after another"
    lines = [f"# bench_tune --grid: {what} ({row['platform']}: {row['device']})", "",
             f"Case {row['case']}, hinge level, {row['starts']} starts x {row['iters']} iterations per plant "
             f"(strategy {row['strategy']}), objective horizon {row['horizon_s']} s at dt {row['dt']} s; plants: "
             "a Sobol' sample of l in [0.10, 0.25] m x m in [0.40, 0.56] kg.", "",
             "| quantity | value |", "| --- | --- |",
             f"| measured: date, commit, host | {row.get('date')}, {row.get('commit')}, {row.get('host')} |"]
    if "grid_wall_s" in row:  # absent with --seq-only
        lines += [f"| batched: wall, compilation included [s] | {row['grid_wall_s']:.2f} |",
                  f"| batched: compilation [s] | {row['grid_compile_s']:.2f} |",
                  f"| batched: warm [s] | {row['grid_warm_s']:.2f} |",
                  f"| batched: iterations run | {row['grid_iterations']} |",
                  f"| batched: plants / wall s | {row['grid_plants_per_s']:.4g} |",
                  f"| batched: plants / warm s | {row['grid_plants_per_warm_s']:.4g} |"]
    if "seq_plants_per_s" in row:
        lines += [f"| sequential ({row['seq_device']}): measured per-plant warm time at {row['seq_iters']} "
                  f"iterations, mean of {row['seq_plants'] - 1} plants after the first [s] | "
                  f"{row['seq_warm_per_plant_s']:.3f} |",
                  f"| sequential: per-plant time extrapolated to {row['iters']} iterations (x {row['iters']} / "
                  f"{row['seq_iters']}) [s] | {row['seq_per_plant_s_extrapolated']:.3f} |",
                  f"| sequential: plants / s (extrapolated) | {row['seq_plants_per_s']:.4g} |",
                  f"| sequential: host cores, 1-min load average during the runs | {row.get('seq_host_cores')}, "
                  f"{row.get('seq_loadavg_1min')} |"]
    if "ratio_wall" in row:
        lines += [f"| ratio: batched plants / wall s over sequential plants / s | {row['ratio_wall']:.3g} |"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--starts", type=int, default=4, help="tuner starts run at once (start 0: the paper's poles)")
    ap.add_argument("--iters", type=int, default=40, help="tuner iterations (Adam)")
    ap.add_argument("--horizon", type=float, default=12.0, help="objective horizon [s] (split over the 4 set-points)")
    ap.add_argument("--dt", type=float, default=5e-3, help="objective step [s]")
    ap.add_argument("--eval-dt", type=float, default=1e-3, help="re-evaluation step [s]")
    ap.add_argument("--lr", type=float, default=0.1)
    ap.add_argument("--patience", type=int, default=20)
    ap.add_argument("--peak-acc-weight", type=float, default=1.0)
    ap.add_argument("--path-weight", type=float, default=Weights().path_dev, help="weight of the smooth path deviation")
    ap.add_argument("--strategy", choices=["starts", "screen"], default=TunerSettings().strategy)
    ap.add_argument("--screen-fraction", type=float, default=TunerSettings().screen_fraction)
    ap.add_argument("--screen-sampler", choices=["sobol", "uniform"], default=TunerSettings().screen_sampler)
    ap.add_argument("--combine", choices=["sum", "smooth_max"], default="smooth_max")
    ap.add_argument("--scales", choices=["paper", "fixed"], default="paper")
    ap.add_argument("--acc-allowance", type=float, default=2.0, help="peak_acc scale = this x the paper's")
    ap.add_argument("--max-random", type=int, default=100_000, help="cap of the equal-wall-time random search")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--mjx-t-max", type=float, default=0.0,
                    help="also fly paper and tuned poles on the full arm system (MJX) for this horizon [s]; 0: off")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grid", type=int, default=0, help="plant-grid mode: tune this many plants at once (0: off)")
    ap.add_argument("--seq-plants", type=int, default=3, help="grid mode: plants tuned one after another (0: none)")
    ap.add_argument("--seq-iters", type=int, default=6, help="grid mode: iterations of the sequential runs")
    ap.add_argument("--seq-only", action="store_true",
                    help="grid mode: only the sequential baseline (the batched run is the GPU's)")
    ap.add_argument("--seq-baseline", default=None, help="grid mode: a grid JSON whose sequential figures to use")
    ap.add_argument("--out", default="reports/bench_tune.md", help="markdown table; rows also to <out>.json")
    args = ap.parse_args(argv)

    if args.grid:
        row = run_grid(args)
        text = grid_table(row)
        print(text)
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text)
        with open(os.path.splitext(args.out)[0] + ".json", "w") as f:
            json.dump({"args": vars(args), "grid": row}, f, indent=2, default=str)
        print(f"wrote {args.out}")
        return [row]

    rows = []
    for name in args.cases:
        t0 = time.perf_counter()
        rows += run_case(name, args)
        print(f"{name}: {time.perf_counter() - t0:.1f} s", flush=True)
        _write(rows, args)  # after every case, so that a run cut off by a time limit keeps its cases
    return rows


def _write(rows: list, args: argparse.Namespace) -> None:
    text = table(rows, args)
    print(text)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        f.write(text)
    with open(os.path.splitext(args.out)[0] + ".json", "w") as f:
        json.dump({"args": vars(args), "device": jax.devices()[0].device_kind, "rows": rows}, f, indent=2, default=str)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
