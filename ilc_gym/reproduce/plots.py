"""The PNGs of :mod:`ilc_gym.reproduce.paper`: Fig. 4 and, per variant, Figs. 5a-7b and the
Kp sweep.

File names are ``fig4_condition.png`` and ``fig<figure>_<variant>.png`` (for example
``fig5b_sign-position.png``), ``kp_sweep_<variant>.png``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ilc_gym.common.folder import save_figure

__all__ = ["plot_all"]

_NAMES = ("Kp", "Kv", "Lp", "Lv")


def plot_all(
    curves: dict,
    out: Path,
    variants: tuple[str, ...],
    figures: dict,
    kp_sweep: np.ndarray,
    trial_5a: int,
    descriptions: dict[str, str],
) -> list[Path]:
    """Write the PNGs; returns their paths.

    Args:
        curves: the arrays :func:`ilc_gym.reproduce.paper.compute` returns.
        out: folder of the PNGs (created).
        variants: the variants to plot (each needs its ``(variant, "5a")`` curves).
        figures: :data:`ilc_gym.reproduce.paper.FIGURES`.
        kp_sweep: the Kp values of the sweep.
        trial_5a: the trial shown as Fig. 5a's "twentieth iteration".
        descriptions: variant -> the title line that names its friction reading.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    def save(fig, name: str) -> None:
        p = out / name
        save_figure(fig, p, dpi=100)
        plt.close(fig)
        paths.append(p)

    z, cond = curves["fig4"]
    fig, ax = plt.subplots(figsize=(5, 3.2), layout="constrained")
    ax.plot(z, cond)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set(xlabel=r"$z=\cos q_2$", ylabel=r"$\|I-\hat A(z)A^{-1}(z)\|_2$", title="Fig. 4")
    save(fig, "fig4_condition.png")
    for v in variants:
        what = descriptions[v]
        qd, dqd, q0, q20 = curves[(v, "5a")]
        fig, axs = plt.subplots(1, 3, figsize=(11, 3.4), layout="constrained")
        for q, lab in ((q0, "l = 0"), (q20, f"l = {trial_5a}")):
            axs[0].plot(q[:, 0], q[:, 1], label=lab)
            axs[1].plot(q[:, 0], q[:, 2], label=lab)
            axs[2].plot(q[:, 1], q[:, 3], label=lab)
        axs[0].plot(qd[:, 0], qd[:, 1], "k--", label="desired")
        axs[1].plot(qd[:, 0], dqd[:, 0], "k--", label="desired")
        axs[2].plot(qd[:, 1], dqd[:, 1], "k--", label="desired")
        axs[0].set(xlabel="q1 [rad]", ylabel="q2 [rad]", title="joint-space path")
        axs[1].set(xlabel="q1 [rad]", ylabel="dq1 [rad/s]", title="phase plane, joint 1")
        axs[2].set(xlabel="q2 [rad]", ylabel="dq2 [rad/s]", title="phase plane, joint 2")
        axs[0].legend(fontsize=8)
        fig.suptitle(f"Fig. 5a: gains (0,0,0,0), {v}: {what}")
        save(fig, f"fig5a_{v}.png")
        for fname, (caption, gains, n_trials, k) in figures.items():
            e = curves[(v, fname)]
            fig, ax = plt.subplots(figsize=(5, 3.4), layout="constrained")
            ell = np.arange(n_trials)
            for i, g in enumerate(gains):
                ax.semilogy(ell, e[i], marker=".", ms=3, label=f"{_NAMES[k]}={g[k]:g}")
            ax.set(xlabel="iteration l", ylabel=r"$e_l^{max}$ [rad]")
            ax.set_title(f"Fig. {fname}: {caption}\n{v}: {what}", fontsize=9)
            ax.grid(True, which="major", alpha=0.3)
            ax.legend(fontsize=8)
            save(fig, f"fig{fname}_{v}.png")
        fig, ax = plt.subplots(figsize=(5, 3.2), layout="constrained")
        ax.plot(kp_sweep, curves[(v, "kp_sweep")], marker=".")
        ax.set(xlabel="Kp (Kv = Lp = Lv = 0)", ylabel=r"$e_0^{max}$ [rad]")
        ax.set_title(f"e_0^max along a fine Kp sweep\n{v}: {what}", fontsize=9)
        save(fig, f"kp_sweep_{v}.png")
    return paths
