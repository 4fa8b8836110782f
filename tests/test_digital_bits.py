"""Speed-ups of the digital kernel and of LearningRun change no result bit.

Each case runs full learning runs (every trial's y, q, tau, u_{l+1}, stats and status
hashed with SHA-256) through :class:`ilc_gym.LearningRun`, single and batched: the
default 1 kHz task at the paper's gains and on the ridge, with position noise, a
diverging run, and at 250 Hz every option of the digital loop. The digests were taken
from the kernel of main before the speed-ups (commit 1643280). They are exact on the
machine they were taken on; on another libm the last bits may move, and then the
pinned first-trial e_0 (hex) tells: if it differs, the digest is not checked.

Regenerate (only with the unmodified kernel!): ``python tests/test_digital_bits.py``.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from numba import njit

from ilc_gym.sim import kernel_parts
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.learning_run import LearningRun

PAPER = (1.0, 8.0, 2.0, 8.0)
RIDGE = (3000.0, 80.0, 3000.0, 40.0)
WILD = (1e5, 1e3, 1e5, 5e3)  # diverges
OFFSETS = np.array([(0.9e-5, 1.7e-5), (0.0, 0.0), (2.3e-5, 0.4e-5), (1.2e-5, 2.0e-5)])

#: name -> (simulator kwargs, gains per run, trials, noise std [rad])
CASES = {
    "paper_1k": ({}, [PAPER], 40, 0.0),
    "ridge_1k": ({}, [RIDGE], 40, 0.0),
    "ridge_1k_noise": ({}, [RIDGE], 40, 2e-5),
    "batch_1k": ({}, [PAPER, RIDGE, WILD, RIDGE], 40, 0.0),
    "batch_1k_noise": ({}, [PAPER, RIDGE, WILD, PAPER], 40, 1e-5),
    "delay0_ideal_v": ({"sample_rate": 250.0, "feedback_delay": 0, "velocity": "ideal"},
                       [RIDGE, PAPER], 10, 0.0),
    "delay3_sub4_sign": ({"sample_rate": 250.0, "feedback_delay": 3, "substeps": 4,
                          "friction": "sign"}, [RIDGE, PAPER], 10, 1e-5),
    "ideal_sensor_noq": ({"sample_rate": 250.0, "encoder_counts": 0, "q_filter_cutoff": 0.0,
                          "velocity_cutoff": 0.0, "torque_limits": None}, [RIDGE, PAPER], 10, 0.0),
    "coarse_limits_load": ({"sample_rate": 250.0, "encoder_counts": 2**10,
                            "joint_limits": ((-0.5, 0.5), (-0.3, 0.3)),
                            "load_torque": (0.05, -0.02)}, [RIDGE, WILD], 10, 0.0),
    "position_coulomb": ({"sample_rate": 250.0, "coulomb_argument": "position"},
                         [RIDGE, PAPER], 10, 0.0),
}  # fmt: skip
#: name -> (e_0 of run 0 (hex), SHA-256 of every output of every trial)
PINNED = {
    "batch_1k": (
        "0x1.614d72a19aa83p-4",
        "a1f5875ca962a579f8ddc586550ccd2f4b5610207189a59eec8a02906ed89946",
    ),
    "batch_1k_noise": (
        "0x1.6128504305226p-4",
        "091c2cea1e722123c3cea2a24016f806460c1c7ba83b21da25cc45114ef4c823",
    ),
    "coarse_limits_load": (
        "0x1.56fb137b5603dp-4",
        "863c131672ad1e06e5c6a35c4ddd85aa0840497377fb6ebda3e58dc98544f100",
    ),
    "delay0_ideal_v": (
        "0x1.6f2c6a5d3d068p-12",
        "add5aaa7810a66231f514cc3153f20b56404a466ee26e9d76909442fa0caae98",
    ),
    "delay3_sub4_sign": (
        "0x1.e440216fe4caep-9",
        "149a6c399416c590f5af0b48c486d4e085724e9c3959c2c40f9266022634f77b",
    ),
    "ideal_sensor_noq": (
        "0x1.988e355c18a21p-12",
        "dddf79c08d3c868f3ea1a68b7278aa414f8411b7ec9f14e10df6ea45980a3397",
    ),
    "paper_1k": (
        "0x1.614d72a19aa83p-4",
        "290c7e7e9765061bbe4859526189a44fa36681b4b2f2795dbb87568546f11843",
    ),
    "position_coulomb": (
        "0x1.76098a58a4887p-12",
        "54828825cbb50a82206a9dd572cefa304f9c96634a5231776ca715143c25f5b0",
    ),
    "ridge_1k": (
        "0x1.75f4fcd25ad7ep-12",
        "3ab9d5c68645f5886da4331e9fecae0e581348b8a7d8d9b14d1589cb1f9aaaee",
    ),
    "ridge_1k_noise": (
        "0x1.aada0c73beddap-12",
        "7b88daed79f9b5a10d2d2aa00bf044b42a285c436afb5c829ea176354fe3ead1",
    ),
}  # fmt: skip


def _run(name: str, batched: bool) -> tuple[str, str]:
    """(e_0 of run 0 as hex, SHA-256 of all outputs of all runs) of case ``name``.

    ``batched``: one LearningRun of B runs (trial_batch), else B LearningRuns of one
    run each (the serial trial). Each run's outputs are hashed on their own, so both
    ways must give the same digest (a batch gives its runs' numbers bit for bit).
    """
    kw, gains, n_trials, std = CASES[name]
    sim = DigitalSimulator(**kw)
    nb = len(gains)
    g_all = np.ascontiguousarray(np.array(gains, dtype=np.float64))
    noise = np.random.default_rng(7).normal(0.0, std, (nb, sim.n_samples, 4)) if std else None
    groups = [list(range(nb))] if batched else [[b] for b in range(nb)]
    digests = [hashlib.sha256() for _ in range(nb)]
    e0 = None
    for group in groups:
        lr = LearningRun(sim, len(group), noise=noise is not None)
        lr.offset[:] = OFFSETS[group]
        if noise is not None:
            lr.noise[:] = noise[group]
        g = np.ascontiguousarray(g_all[group])
        for _ in range(n_trials):
            lr.trial(g)
            e0 = float(lr.stats[0, 0]) if e0 is None else e0
            for i, b in enumerate(group):
                for arr in (lr.y, lr.q, lr.tau, lr.u, lr.stats, lr.status):
                    digests[b].update(np.ascontiguousarray(arr[i]).tobytes())
    total = hashlib.sha256(b"".join(d.digest() for d in digests))
    return float(e0).hex(), total.hexdigest()


@pytest.mark.parametrize("name", sorted(CASES))
def test_digital_runs_are_bit_identical_to_the_kernel_before_the_speed_ups(name):
    e0_pinned, digest = PINNED[name]
    for batched in (True, False):
        e0, got = _run(name, batched)
        if e0 != e0_pinned:  # another libm: the pinned digests do not apply
            assert float.fromhex(e0) == pytest.approx(float.fromhex(e0_pinned), rel=1e-9)
            pytest.skip("libm differs from the one the digests were taken with")
        assert got == digest, "batched" if batched else "one by one"


if __name__ == "__main__":  # regenerate the pins (with the unmodified kernel only)
    for case in sorted(CASES):
        e0, d = _run(case, True)
        assert _run(case, False) == (e0, d)
        print(f'    "{case}": ("{e0}", "{d}"),')


@njit
def _libm_tanh(r):  # the libm tanh the kernels call
    out = np.empty_like(r)
    for i in range(r.size):
        out[i] = math.tanh(r[i])
    return out


@njit
def _shapes_of(x, eps):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = kernel_parts._shape(x[i], 1.0, eps)
    return out


def test_tanh_is_exactly_one_where_the_shortcut_skips_it():
    # kernel_parts._shape returns +-1 for |x| >= 20 eps without calling tanh(x / eps); that is
    # exact because libm's tanh rounds to +-1.0 from |r| ~ 19.1 on (checked on [19.5, 23])
    rng = np.random.default_rng(0)
    r = np.concatenate([rng.uniform(19.5, 23.0, 200_000), [19.5, 20.0, 21.999999999, 22.0]])
    assert np.all(_libm_tanh(r) == 1.0) and np.all(_libm_tanh(-r) == -1.0)
    for eps in (1e-2, 3e-3, 0.5, 7.0, 1e-300, 5e-324, 1e300):  # normal, subnormal, huge
        thr = 20.0 * eps
        x = np.concatenate([
            rng.uniform(-40.0, 40.0, 20_000) * eps,
            [thr, -thr, np.nextafter(thr, 0.0), -np.nextafter(thr, 0.0), 0.0, -0.0],
            [np.inf, -np.inf, np.nan],
        ])  # fmt: skip
        with np.errstate(all="ignore"):
            want = _libm_tanh(x / eps)
        assert _shapes_of(x, eps).tobytes() == want.tobytes(), eps


@pytest.mark.parametrize("digital", [True, False])
def test_runs_that_do_not_record_trajectories_give_the_same_bits(digital):
    # record=False skips the kernels' writes of q (and of y, tau): the learning must not
    # depend on them. Batched (with a diverging run) and single, 3 trials each.
    from ilc_gym.sim.simulator import ILCSimulator

    sim = DigitalSimulator(sample_rate=250.0) if digital else ILCSimulator(n_samples=201)
    gains = np.array([RIDGE, PAPER, WILD]) if digital else np.array([PAPER, WILD, PAPER])
    for nb in (3, 1):
        runs = [LearningRun(sim, nb, record=rec) for rec in (True, False)]
        for r in runs:
            r.offset[:] = OFFSETS[:nb]
        for _ in range(3):
            for r in runs:
                r.trial(np.ascontiguousarray(gains[:nb]))
            on, off = runs
            for name in ("u", "stats", "status"):
                assert getattr(on, name).tobytes() == getattr(off, name).tobytes(), (nb, name)
        assert off.q.shape == (nb, 0, 4) and off.y.shape[1] == 0 and off.tau.shape[1] == 0
        assert on.q.shape == (nb, sim.n_samples, 4) and np.any(on.q != 0.0)
