"""The best constant gains of ``TT3000DigitalILC-v0``: selected on validation, reported on test.

Every constant answer the committed studies hold (the digital ladder's non-RL runs, both
digital comparisons, the sequential study's ``cmaes-constant`` fit and the gains the
sequential study paired against) is a candidate. The script

1. scores every distinct candidate on the task's **validation** set (64 reset seeds of
   :mod:`ilc_gym.envs.splits`) and keeps the best validation mean;
2. polishes it by a local CMA-ES search (the ``cmaes`` package, in the env's action
   coordinates, step ``--sigma``) on **training** episodes (``--n-train`` reset seeds
   below ``2**32``, the same for every candidate), and keeps the polished point only if
   its validation mean is higher;
3. reports the chosen gains on the **test** set, paired with the gains the sequential
   study used before (the best single episode at reset seed 0).

Writes ``experiments/results/best_constants.json`` and ``.md``. Run:
``python experiments/best_constants.py`` (2,062 s on 2 cores shared with other jobs). Every
number is deterministic; wall times go to the JSON's ``wall_time`` field only.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from agents.study.jobstore import read_job_file, write_json_atomic
from agents.tuners.budget import make_vec, replay, training_seed
from agents.tuners.evaluate import judge
from agents.tuners.methods import RL_METHODS
from agents.tuners.protocol import EnvConfig, task_constants

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
ENV = {"env_id": "TT3000DigitalILC-v0"}
#: the gains the sequential study paired against: the digital ladder's best seed-0 episode
SEED0_WINNER = (3528.342200436486, 105.05556097171699, 3428.0676446224734, 51.13116065492406)


def candidates() -> dict[str, tuple[float, ...]]:
    """Distinct constant answers of the committed digital studies -> where each is from."""
    found: dict[tuple[float, ...], str] = {}

    def add(g: object, src: str) -> None:
        key = tuple(float(x) for x in np.asarray(g, dtype=float).ravel())
        if len(key) == 4:
            found.setdefault(key, src)

    for p in sorted((RESULTS / "ladder_digital" / "jobs").glob("*.json")):
        rec, _ = read_job_file(p)
        if rec["method"].removesuffix("-inc") not in RL_METHODS and "policy" not in rec:
            add(rec["gains"], f"ladder_digital/{p.stem}")
    for folder in ("compare_digital", "compare_digital_quick"):
        for p in sorted((RESULTS / folder / "jobs").glob("*.json")):
            rec, _ = read_job_file(p)
            res = rec["result"]
            if rec["method"].removesuffix("-inc") not in RL_METHODS and "policy" not in res:
                add(res["gains"], f"{folder}/{p.stem}")
    fit, _ = read_job_file(RESULTS / "sequential" / "jobs" / "fit__digital__cmaes-constant.json")
    add(fit["policy"]["gains"], "sequential/fit__digital__cmaes-constant")
    add(SEED0_WINNER, "sequential: best constants paired against (ladder's best at seed 0)")
    return {src: g for g, src in found.items()}


class Training:
    """Mean return of candidate gains over fixed training episodes, one batched call."""

    def __init__(self, n_train: int, seed: int) -> None:
        self.cfg = EnvConfig.from_env_kwargs({**ENV, "action_mode": "absolute"})
        self.space, _, self.bound = task_constants(self.cfg)
        self.seeds = [training_seed(seed, i) for i in range(n_train)]
        self._vecs: dict[int, object] = {}

    def means(self, gains: np.ndarray) -> np.ndarray:
        n = len(gains) * len(self.seeds)
        if n not in self._vecs:
            self._vecs[n] = make_vec(self.cfg, n)
        g = np.repeat(np.asarray(gains, dtype=float), len(self.seeds), axis=0)
        ep = replay(self._vecs[n], self.space, g, self.seeds * len(gains), self.cfg.horizon,
                    self.bound)  # fmt: skip
        return ep.returns.reshape(len(gains), len(self.seeds)).mean(axis=1)


def polish(start: np.ndarray, args: argparse.Namespace) -> dict:
    """CMA-ES from ``start`` on the training episodes; the best training mean it found."""
    from cmaes import CMA

    tr = Training(args.n_train, args.seed)
    x0 = tr.space.coords(np.asarray(start, dtype=float))
    opt = CMA(mean=x0, sigma=args.sigma, bounds=np.array([[-1.0, 1.0]] * 4),
              seed=args.seed, population_size=args.popsize)  # fmt: skip
    best_x, best_f = x0, float(tr.means(start[None])[0])
    for _ in range(args.generations):
        xs = np.stack([opt.ask() for _ in range(opt.population_size)])
        f = tr.means(np.stack([tr.space.to_gains(x) for x in xs]))
        opt.tell([(x, -v) for x, v in zip(xs, f, strict=True)])
        i = int(np.argmax(f))
        if f[i] > best_f:
            best_x, best_f = xs[i], float(f[i])
    return {"gains": tr.space.to_gains(best_x).tolist(), "training_mean": best_f,
            "start_training_mean": float(tr.means(start[None])[0]),
            "n_train": args.n_train, "generations": args.generations,
            "popsize": args.popsize, "sigma": args.sigma}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-train", type=int, default=32, help="training episodes per candidate")
    p.add_argument("--generations", type=int, default=15, help="CMA-ES generations")
    p.add_argument("--popsize", type=int, default=8, help="CMA-ES population")
    p.add_argument("--sigma", type=float, default=0.05, help="CMA-ES step (action coordinates)")
    p.add_argument("--seed", type=int, default=0, help="seed of the training seeds and CMA-ES")
    p.add_argument("--out", type=Path, default=RESULTS / "best_constants.json")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    cands = candidates()
    val = {src: judge(g, ENV, split="validation") for src, g in cands.items()}
    order = sorted(val, key=lambda s: -val[s]["mean"])
    top = order[0]
    pol = polish(np.asarray(cands[top]), args)
    pol_val = judge(pol["gains"], ENV, split="validation")
    chosen = "polished" if pol_val["mean"] > val[top]["mean"] else "selected"
    gains = pol["gains"] if chosen == "polished" else list(cands[top])
    test = judge(gains, ENV)
    old = judge(list(SEED0_WINNER), ENV)
    d = np.asarray(test["returns"]) - np.asarray(old["returns"])
    doc = {
        "task": ENV["env_id"],
        "gains": gains,
        "chosen": chosen,
        "selected": {"source": top, "gains": list(cands[top]), "validation": val[top]},
        "polished": {**pol, "validation": pol_val},
        "test": test,
        "seed0_winner": {"gains": list(SEED0_WINNER), "test": old},
        "paired_vs_seed0_winner": {
            "diff": float(d.mean()),
            "se": float(d.std(ddof=1) / np.sqrt(d.size)),
        },
        "candidates": [
            {
                "source": s,
                "gains": list(cands[s]),
                "validation_mean": val[s]["mean"],
                "validation_se": val[s]["se"],
            }
            for s in order
        ],
        "wall_time": time.perf_counter() - t0,
    }
    write_json_atomic(args.out, doc)
    args.out.with_suffix(".md").write_text(render_md(doc))
    print(render_md(doc))
    return 0


def render_md(doc: dict) -> str:
    g = lambda v: "(" + ", ".join(f"{x:.4g}" for x in v) + ")"  # noqa: E731
    s, pol, t, o = doc["selected"], doc["polished"], doc["test"], doc["seed0_winner"]
    pv = doc["paired_vs_seed0_winner"]
    lines = [
        f"# The best constant gains of `{doc['task']}`", "",
        f"{len(doc['candidates'])} distinct constant answers of the committed studies, each "
        "scored on the validation set (64 seeds); the best, polished by CMA-ES on "
        f"{pol['n_train']} training episodes, kept if its validation mean is higher; the "
        "choice reported on the test set (128 seeds). Returns: mean ± standard error.", "",
        "| gains (Kp, Kv, Lp, Lv) | what | validation | test |", "|---|---|---|---|",
        f"| {g(s['gains'])} | best validation mean ({s['source']}) | "
        f"{s['validation']['mean']:.3f} ± {s['validation']['se']:.3f} | |",
        f"| {g(pol['gains'])} | polished on training episodes | "
        f"{pol['validation']['mean']:.3f} ± {pol['validation']['se']:.3f} | |",
        f"| **{g(doc['gains'])}** | **the best constants** ({doc['chosen']}) | | "
        f"**{t['mean']:.3f} ± {t['se']:.3f}** |",
        f"| {g(o['gains'])} | the best single episode at reset seed 0 (the gains paired "
        f"against before) | | {o['test']['mean']:.3f} ± {o['test']['se']:.3f} |", "",
        f"Paired on the test set, the best constants against the seed-0 winner: "
        f"{pv['diff']:+.3f} ± {pv['se']:.3f}.", "",
        "The five best candidates on validation:", "",
        "| gains | source | validation |", "|---|---|---|",
    ]  # fmt: skip
    for c in doc["candidates"][:5]:
        lines.append(f"| {g(c['gains'])} | {c['source']} | {c['validation_mean']:.3f} ± "
                     f"{c['validation_se']:.3f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
