"""``ilc-gym rl-study``: RL set up as the field sets up low-dimensional control, trained
long, selected on validation seeds, judged on the test set against the best constants
and the switch rule.

Every run trains one agent of the ``zoo`` hyperparameter set (``agents/hyperparams/zoo``)
in the residual action mode around the task's best constants
(:data:`agents.study.sequential.BEST_CONSTANTS`, chosen on validation seeds), on the
training episodes of the task (the robot family: a fresh training robot at every reset,
domain randomization). Its checkpoints are compared on validation seeds (the family:
the held-out draws 16-31) and the best is the answer; its closed-loop episodes on the
test set (:meth:`agents.study.sequential.SequentialConfig.eval_sets`, the same
episodes as the sequential study's) are paired seed by seed with those of the best
constants and of the fitted switch rule, read from the committed sequential study.

The ablation (``--ablation``) trains PPO on the digital task from the project's old
setup (the default hyperparameters in the absolute mode), with one change at a time,
and the full ``zoo`` setup, each judged by its final policy, so that a reader sees which
change matters.

Each run is a piece under ``OUT/jobs`` (checked job files; a rerun resumes), with its
model under ``OUT/models`` (its sha256 in the job file).
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from agents.study import stats
from agents.study.jobstore import JobStore, check_out_dir, prepare_out, write_json_atomic
from agents.study.sequential import BEST_CONSTANTS, SequentialConfig
from ilc_gym.common.cli import Parser, UsageError
from ilc_gym.common.folder import atomic_write_text, command_locks, save_figure

__all__ = ["ABLATION", "ALGOS", "TASKS", "main", "pieces", "run_piece", "summarize"]

TASKS = ("digital", "v0", "family")
ALGOS = ("ppo", "sac", "td3")
#: the ablation's variants: name -> (setup, action mode, overrides); each is the old
#: setup with one change, then all of them (the ``zoo`` set, judged by its final policy)
ABLATION: dict[str, tuple[str, str, dict[str, Any]]] = {
    "old": ("default", "absolute", {}),
    "+residual": ("default", "residual", {}),
    "+small-std": ("default", "absolute", {"policy_kwargs": {"net_arch": [64, 64],
                                                             "log_std_init": -3.0}}),
    "+normalize": ("default", "absolute", {"normalize": {"obs": True, "reward": True}}),
    "+end-terminal": ("default", "absolute", {"end_is_terminal": True}),
    "zoo": ("zoo", "residual", {"validate_every": 0}),
}  # fmt: skip
#: the sequential study's committed pieces: the rivals' episodes on the same test set
SEQUENTIAL_JOBS = Path("experiments/results/sequential/jobs")
RIVALS = ("best-constants", "cmaes-switch")


def _base(task: str) -> list[float]:
    return [float(g) for g in BEST_CONSTANTS[task][0]]


def run_piece(spec: dict[str, Any]) -> dict[str, Any]:
    """Train one agent (``spec``: task, algo, seed, timesteps, setup, mode, overrides,
    out, key), then its closed-loop episodes on the task's test set. Runs in a worker."""
    import numba
    import torch

    from agents.tuners.evaluate import rollout_episodes
    from agents.tuners.model_files import save_model
    from agents.tuners.protocol import EnvConfig
    from agents.tuners.rl import RLTuner

    numba.set_num_threads(1)  # one core per piece; the pool runs them side by side
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    cfg = SequentialConfig()
    task, mode = spec["task"], spec["mode"]
    act_kw: dict[str, Any] = {"action_mode": mode}
    if mode == "residual":
        act_kw["base_gains"] = _base(task)
    fit_kw = {**cfg.fit_kwargs(task), **act_kw}
    hp = {**spec["overrides"], "n_timesteps": spec["timesteps"]}
    tuner = RLTuner(spec["algo"], mode, setup=spec["setup"], hyperparams=hp, torch_threads=1)
    res = tuner.tune(10**9, spec["seed"], {k: v for k, v in fit_kw.items() if k != "action_mode"})
    eps = [rollout_episodes(tuner.predictor, EnvConfig.from_env_kwargs({**kw, **act_kw}), seeds)
           for kw, seeds in cfg.eval_sets(task)]  # fmt: skip
    out = Path(spec["out"])
    (out / "models").mkdir(parents=True, exist_ok=True)
    model = save_model(tuner.model, out, f"models/{spec['key']}.zip")  # with its sha256
    ex = res.extra
    return {
        "task": task, "algo": spec["algo"], "seed": spec["seed"], "setup": spec["setup"],
        "mode": mode, "variant": spec.get("variant"),
        "returns": [float(x) for ep in eps for x in ep.returns],
        "diverged": int(sum(int(ep.diverged.sum()) for ep in eps)),
        "train_steps": ex["train_steps"], "trials_spent": res.trials_spent,
        "validation_curve": ex.get("validation_curve"),
        "selected_train_steps": ex.get("selected_train_steps"),
        "selected_validation_mean": ex.get("selected_validation_mean"),
        "normalizer": ex.get("normalizer"), "hyperparams": ex["hyperparams"],
        "loop": ex.get("loop"), "model": model,
        "wall_s": time.perf_counter() - t0,
    }  # fmt: skip


def pieces(
    tasks: tuple[str, ...],
    algos: tuple[str, ...],
    seeds: int,
    timesteps: dict[str, int],
    ablation_steps: int,
    ablation_seeds: int,
) -> list[dict[str, Any]]:
    """The runs, in the order they are started: the first two seeds of every (task,
    algo), the ablation, then the remaining seeds (so a budget cut short still has
    every row)."""
    main: list[dict[str, Any]] = []
    for s in range(seeds):
        for task in tasks:
            for algo in algos:
                steps = timesteps[algo] if task == "digital" else min(timesteps[algo], 300_000)
                main.append({"key": f"{task}__{algo}-zoo__s{s}", "task": task, "algo": algo,
                             "seed": s, "timesteps": steps, "setup": "zoo", "mode": "residual",
                             "overrides": {}})  # fmt: skip
    abl = [{"key": f"ablation__{name.lstrip('+')}__ppo__s{s}", "task": "digital", "algo": "ppo",
            "seed": s, "timesteps": ablation_steps, "setup": setup, "mode": mode,
            "overrides": ov, "variant": name}
           for s in range(ablation_seeds)
           for name, (setup, mode, ov) in ABLATION.items()]  # fmt: skip
    first = [p for p in main if p["seed"] < 2]
    rest = [p for p in main if p["seed"] >= 2]
    return first + abl + rest


#: the headroom study's per-draw oracles on the same held-out episodes (draw-major)
HEADROOM = Path("experiments/results/headroom_digital/headroom.json")


def _rivals(task: str) -> dict[str, np.ndarray]:
    """The best constants' and the switch rule's test-set returns (sequential study);
    on the robot family also the per-draw oracles' (headroom study), whose robust
    constants are the same episodes as the best constants' (checked to 1e-6)."""
    out = {}
    for m in RIVALS:
        d = json.loads((SEQUENTIAL_JOBS / f"eval__{task}__{m}.json").read_text())
        out[m] = np.asarray(d["data"]["returns"], dtype=np.float64)
    if task == "family":
        evals = json.loads(HEADROOM.read_text())["evals"]
        robust = np.array([x for e in evals for x in e["returns"]["robust"]])
        if not np.allclose(robust, out["best-constants"], rtol=0, atol=1e-6):
            raise ValueError(f"{HEADROOM} was judged on other episodes than the sequential study")
        out["oracle"] = np.array([x for e in evals for x in e["returns"]["oracle"]])
    return out


def headroom_share(runs: list[dict[str, Any]], robust: np.ndarray, oracle: np.ndarray) -> dict:
    """The share of the headroom from the robust constants to the per-draw oracles that
    the runs capture: mean(RL - robust) / mean(oracle - robust) over the held-out
    episodes, per training seed; their mean with a 95 % bootstrap interval that
    resamples training seeds and, within each, the held-out draws (episodes)."""
    gap = oracle - robust
    a = np.array([np.asarray(r["returns"]) - robust for r in runs])  # (seeds, episodes)
    per = a.mean(axis=1) / gap.mean()
    rng = np.random.default_rng(0)
    reps = []
    for _ in range(2000):
        si = rng.integers(0, a.shape[0], a.shape[0])
        ei = rng.integers(0, a.shape[1], a.shape[1])
        reps.append(a[np.ix_(si, ei)].mean() / gap[ei].mean())
    lo, hi = np.quantile(reps, [0.025, 0.975])
    return {"headroom": float(gap.mean()), "per_seed": per.tolist(), "share": float(per.mean()),
            "ci95": [float(lo), float(hi)]}  # fmt: skip


def _paired(runs: list[dict[str, Any]], ref: np.ndarray) -> dict[str, Any]:
    """Each run's paired mean difference over the test episodes; their mean over
    training seeds, with the standard error across seeds and a bootstrap interval."""
    per = np.array([np.mean(np.asarray(r["returns"]) - ref) for r in runs])
    se = float(per.std(ddof=1) / np.sqrt(per.size)) if per.size > 1 else float("nan")
    _, lo, hi = stats.stratified_bootstrap_ci(per[:, None], stats.mean, reps=2000, seed=0)
    return {"per_seed": per.tolist(), "mean": float(per.mean()), "se_seeds": se,
            "ci95": [lo, hi]}  # fmt: skip


def summarize(records: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Rows by task and algorithm (and the ablation's by variant): per-seed test means,
    IQM over seeds x episodes with a stratified bootstrap interval (runs resampled
    within each test episode), and the paired differences with the rivals."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for key, r in sorted(records.items()):
        name = f"ppo {r['variant']}" if key.startswith("ablation__") else f"{r['algo']}-zoo"
        groups.setdefault((r["task"], name), []).append(r)
    out: dict[str, Any] = {}
    for (task, name), runs in groups.items():
        rivals = _rivals(task)
        a = np.array([r["returns"] for r in runs])  # (seeds, episodes)
        point, lo, hi = stats.stratified_bootstrap_ci(a, stats.iqm, reps=2000, seed=0)
        row = {
            "seeds": [r["seed"] for r in runs], "n_seeds": len(runs),
            "test_means": a.mean(axis=1).tolist(), "mean": float(a.mean()),
            "iqm": [point, lo, hi], "diverged": int(sum(r["diverged"] for r in runs)),
            "train_steps": [r["train_steps"] for r in runs],
            "selected_train_steps": [r["selected_train_steps"] for r in runs],
            "wall_s": [r["wall_s"] for r in runs],
        }  # fmt: skip
        for m, ref in rivals.items():
            row[f"vs_{m}"] = _paired(runs, ref)
            row[f"{m}_mean"] = float(ref.mean())
        if "oracle" in rivals:
            row["headroom_share"] = headroom_share(runs, rivals["best-constants"],
                                                   rivals["oracle"])  # fmt: skip
        out.setdefault(task, {})[name] = row
    return out


TASK_TITLES = {
    "digital": "TT3000DigitalILC-v0 (the benchmark)",
    "v0": "TT3000ILC-v0 (deterministic: one test episode)",
    "family": "The robot family (16 held-out draws x 3 seeds)",
}


def _table(rows: dict[str, Any], first: str) -> list[str]:
    out = [
        f"| {first} | seeds | steps | selected at | test mean | IQM [95% CI] "
        "| vs best constants | vs switch rule |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        vb, vs = r["vs_best-constants"], r["vs_cmaes-switch"]
        steps = "/".join(f"{s:,}" for s in sorted(set(r["train_steps"])))
        sel = [x for x in r["selected_train_steps"] if x is not None]
        at = (
            "final"
            if not sel
            else ", ".join(f"{x // 1000}k" if x >= 1000 else "start" for x in sel)
        )
        se = lambda v: "" if not np.isfinite(v["se_seeds"]) else f" ± {v['se_seeds']:.3f}"  # noqa: E731
        out.append(
            f"| {name} | {r['n_seeds']} | {steps} | {at} | {r['mean']:.3f} "
            f"| {r['iqm'][0]:.3f} [{r['iqm'][1]:.3f}, {r['iqm'][2]:.3f}] "
            f"| {vb['mean']:+.3f}{se(vb)} | {vs['mean']:+.3f}{se(vs)} |"
        )
    return out


def render(summary: dict[str, Any]) -> str:
    """The Markdown report: per task the zoo rows, then the digital task's ablation."""
    lines = ["# RL set up by field practice, judged on the test set", "",
             "Each row: training seeds, training steps (trials), the checkpoint chosen on "
             "validation seeds (k = thousand steps), the mean test return over seeds and "
             "episodes, its IQM with a 95 % stratified bootstrap interval, and the paired "
             "difference with the best constants and with the fitted switch rule on the same "
             "test episodes: the mean over training seeds ± its standard error across "
             "seeds.", ""]  # fmt: skip
    for task in TASKS:
        rows = {n: r for n, r in summary.get(task, {}).items() if not n.startswith("ppo ")}
        if not rows:
            continue
        r0 = next(iter(rows.values()))
        lines += [f"## {TASK_TITLES[task]}", "",
                  f"Best constants {r0['best-constants_mean']:.3f}, switch rule "
                  f"{r0['cmaes-switch_mean']:.3f}"
                  + (f", per-draw oracles {r0['oracle_mean']:.3f}" if "oracle_mean" in r0
                     else "") + ".", ""]  # fmt: skip
        lines += _table(rows, "agent")
        shares = {n: r["headroom_share"] for n, r in rows.items() if "headroom_share" in r}
        if shares:
            h = next(iter(shares.values()))["headroom"]
            lines += ["", "Share of the headroom from the robust constants to the per-draw "
                      f"oracles ({h:+.2f}) that each agent captures (95 % bootstrap interval "
                      "over training seeds and held-out episodes):", ""]  # fmt: skip
            for n, sh in shares.items():
                lines.append(f"- {n}: {sh['share']:+.2f} [{sh['ci95'][0]:+.2f}, "
                             f"{sh['ci95'][1]:+.2f}]")  # fmt: skip
        lines.append("")
    abl = {n.removeprefix("ppo "): r for n, r in summary.get("digital", {}).items()
           if n.startswith("ppo ")}  # fmt: skip
    if abl:
        order = [n for n in ABLATION if n in abl]
        lines += [
            "## Ablation: PPO on the benchmark, one change at a time",
            "",
            "From the old setup (SB3's defaults from `agents/hyperparams/ppo.yml`, the "
            "absolute action mode) one change at a time, then all of them (`zoo`); "
            "every variant trains equally long and is judged by its final policy.",
            "",
        ]
        lines += _table({n: abl[n] for n in order}, "variant")
        lines.append("")
    return "\n".join(lines)


def plot(records: dict[str, dict[str, Any]], path: Path) -> None:
    """Validation curves of the zoo runs: mean validation return against training steps,
    one panel per task, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    runs = [r for k, r in sorted(records.items()) if not k.startswith("ablation__")
            and r.get("validation_curve")]  # fmt: skip
    tasks = [t for t in TASKS if any(r["task"] == t for r in runs)]
    if not tasks:
        return
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.4), squeeze=False)
    colors = {"ppo": "tab:blue", "sac": "tab:orange", "td3": "tab:green"}
    for ax, task in zip(axes[0], tasks, strict=True):
        seen = set()
        for r in (r for r in runs if r["task"] == task):
            c = r["validation_curve"]
            label = None if r["algo"] in seen else f"{r['algo']}-zoo"
            seen.add(r["algo"])
            ax.plot([p["train_steps"] for p in c], [p["validation_mean"] for p in c],
                    color=colors[r["algo"]], alpha=0.7, label=label)  # fmt: skip
        ax.set_title(TASK_TITLES[task].split(" (")[0])
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
        ax.set_xlabel("training steps (trials)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("validation mean return")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)  # through no link
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """``ilc-gym rl-study``."""
    p = Parser(prog="ilc-gym rl-study", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="the study's folder (resumes if it exists)")
    p.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS))
    p.add_argument("--algos", nargs="+", choices=ALGOS, default=list(ALGOS))
    p.add_argument("--seeds", type=int, default=5, help="training seeds per (task, algo)")
    p.add_argument("--ppo-timesteps", type=int, default=300_000)
    p.add_argument("--offpolicy-timesteps", type=int, default=100_000)
    p.add_argument("--ablation-timesteps", type=int, default=50_000)
    p.add_argument("--ablation-seeds", type=int, default=2, help="0: no ablation")
    p.add_argument("--workers", type=int, default=2, help="runs side by side (processes)")
    p.add_argument("--only", nargs="+", default=None,
                   help="run only these runs (keys as in OUT/jobs), in this order")  # fmt: skip
    p.add_argument("--report", action="store_true",
                   help="run nothing: write the report of the runs done so far")  # fmt: skip
    argv_ = sys.argv[1:] if argv is None else list(argv)
    args = p.parse_args(argv_)
    for opt in ("seeds", "workers", "ppo_timesteps", "offpolicy_timesteps", "ablation_timesteps"):
        if not 1 <= getattr(args, opt) <= 10**7:
            raise UsageError(f"--{opt.replace('_', '-')}", "must lie in [1, 10**7]")
    if not 0 <= args.ablation_seeds <= 20:
        raise UsageError("--ablation-seeds", "must lie in [0, 20]")
    todo = pieces(tuple(args.tasks), tuple(args.algos), args.seeds,
                  {"ppo": args.ppo_timesteps, "sac": args.offpolicy_timesteps,
                   "td3": args.offpolicy_timesteps},
                  args.ablation_timesteps, args.ablation_seeds)  # fmt: skip
    config = {"command": "rl-study", "tasks": args.tasks, "algos": args.algos,
              "seeds": args.seeds, "ppo_timesteps": args.ppo_timesteps,
              "offpolicy_timesteps": args.offpolicy_timesteps,
              "ablation_timesteps": args.ablation_timesteps,
              "ablation_seeds": args.ablation_seeds}  # fmt: skip
    # every check before the folder is claimed: a refused command leaves no trace
    if args.only is not None and args.report:
        raise UsageError("--only", "runs pieces and --report runs none: give one of them")
    if args.only is not None:  # in the order given
        by_key = {p["key"]: p for p in todo}
        unknown = [k for k in args.only if k not in by_key]
        if unknown:
            raise UsageError("--only", f"no such run in this study: {', '.join(unknown)}")
        todo = [by_key[k] for k in dict.fromkeys(args.only)]
    out = check_out_dir(args.out)  # the last check: it makes the (empty) folder
    with command_locks():
        prepare_out(out, config, overwrite=False)
        if not args.report:  # the study's command: --only picks runs of it, in an order
            cut = argv_[: argv_.index("--only")] if "--only" in argv_ else argv_
            atomic_write_text(out / "command.txt", "ilc-gym rl-study " + shlex.join(cut) + "\n")
        store = JobStore(out / "jobs", describe=lambda key: {"key": key, "judged_on": "test set"})
        left = [] if args.report else [p for p in todo if not store.done(p["key"])]
        n_done = sum(store.done(p["key"]) for p in todo)
        if args.report:
            print(f"rl-study: reporting the {n_done} of {len(todo)} runs done", file=sys.stderr)
        else:
            print(f"rl-study: {len(todo) - len(left)} of {len(todo)} runs done before; "
                  f"{len(left)} to run on {args.workers} workers", file=sys.stderr)  # fmt: skip
        t0 = time.perf_counter()
        with ProcessPoolExecutor(max_workers=max(1, min(args.workers, len(left)))) as pool:
            futs = {pool.submit(run_piece, {**p, "out": str(out)}): p for p in left}
            for i, f in enumerate(as_completed(futs), 1):
                p = futs[f]
                rec = f.result()
                store.save(p["key"], rec)
                print(f"[{i}/{len(left)}] {p['key']}: test mean {np.mean(rec['returns']):.3f} "
                      f"({rec['wall_s']:.0f} s; total {time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr, flush=True)  # fmt: skip
        records = {p["key"]: store.load(p["key"]) for p in todo if store.done(p["key"])}
        summary = summarize(records)
        write_json_atomic(out / "rl_study.json", {"config": config, "summary": summary})
        atomic_write_text(out / "rl_study.md", render(summary))
        plot(records, out / "rl_study.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
