"""The kernel's specialised compilations agree bit for bit, and with the pre-speed-up kernel.

``kernel.trial`` dispatches to ``_trial_nominal`` (no noise, no limits) or to
``_trial_general`` (every option read at run time). Both are compiled from one body,
so on nominal inputs they must agree to the last bit. The pinned values are e_l^max
of the kernel before the scalar rewrite, to 1e-12 relative (exact on the machine they
were taken on; a different libm may move the last bits).
"""

import itertools
from pathlib import Path

import numpy as np
import pytest

from ilc_gym.bench.simulator import DEFAULT_PROBE, BenchConfig, bench_simulator, load_probe
from ilc_gym.common.gains import PAPER_GAINS
from ilc_gym.sim import kernel
from ilc_gym.sim.simulator import ILCSimulator


def _trial(fn, sim, pt, pe, u, w, gains, ext, noise):
    n = sim.n_samples
    out = (np.zeros((n, 4)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(kernel.N_STATS))
    status = fn(
        pt, pe, sim.traj, sim.h, sim.x0, u, w, gains, sim.current_operator,
        sim.divergence_bound, ext, noise, *out,
    )  # fmt: skip
    return (np.array([status], dtype=np.float64), *out)


@pytest.mark.parametrize(
    ("friction", "argument", "operator", "gravity", "share"),
    list(itertools.product(("sign", "tanh"), ("velocity", "position"), ("previous", "current"),
                           (False, True), (True, False))),
)  # fmt: skip
def test_nominal_path_equals_general_path_bit_for_bit(friction, argument, operator, gravity, share):
    sim = ILCSimulator(
        friction=friction, coulomb_argument=argument, operator=operator, n_samples=201
    )
    pt, pe = sim.pt.copy(), sim.pe.copy()
    if gravity:
        pt[7:9], pe[7:9] = (0.3, 0.1), (0.25, 0.12)
    if not share:  # the model uses the other Coulomb law
        pe[9], pe[10] = 1.0 - pe[9], 0.02
    rng = np.random.default_rng(3)
    u = rng.normal(0.0, 0.1, (sim.n_samples, 2))
    w = rng.normal(0.0, 0.1, (sim.n_samples, 2)) if operator == "current" else 0.0 * u
    ext = sim.ext.copy()
    ext[6:8] = (0.05, -0.02)  # a load is allowed on the nominal path
    no_noise = np.zeros((0, 4))
    for gains in (np.array(PAPER_GAINS), np.array([1e4, 1e3, 1e4, 5e3])):  # converging, diverging
        a = _trial(kernel._trial_nominal, sim, pt, pe, u, w, gains, ext, no_noise)
        b = _trial(kernel._trial_general, sim, pt, pe, u, w, gains, ext, no_noise)
        c = _trial(kernel.trial, sim, pt, pe, u, w, gains, ext, no_noise)
        for x, y, z in zip(a, b, c, strict=True):
            assert x.tobytes() == y.tobytes() == z.tobytes()


def test_infinite_limits_on_the_general_path_change_no_bit():
    # saturation at +-inf is the identity (numba's min/max propagate NaN), so skipping it
    # on the nominal path is exact; a finite limit above every request is exact too
    sim = ILCSimulator()
    u = sim.zero_feedforward()
    no_noise = np.zeros((0, 4))
    gains = np.array(PAPER_GAINS)
    ref = _trial(kernel._trial_nominal, sim, sim.pt, sim.pe, u, u, gains, sim.ext, no_noise)
    loose = sim.ext.copy()
    loose[0:6] = (1e3, 1e3, -1e3, -1e3, 1e3, 1e3)
    for ext in (sim.ext, loose):
        got = _trial(kernel._trial_general, sim, sim.pt, sim.pe, u, u, gains, ext, no_noise)
        for x, y in zip(ref, got, strict=True):
            assert x.tobytes() == y.tobytes()


# e_l^max, l = 0..4, at the paper's gains, from the kernel before the scalar rewrite
PINNED = {
    "tanh": ("0x1.5ff0054816046p-4", "0x1.114379b5e031fp-5", "0x1.2226c01e617aap-6",
             "0x1.177788326c514p-7", "0x1.e39ad96d74661p-9"),
    "sign": ("0x1.60c719e835d03p-4", "0x1.fb7cbe8338ebfp-6", "0x1.eba16ac159394p-7",
             "0x1.e1dda6c1bfd24p-8", "0x1.1279ea2f91484p-8"),
    "current_position": ("0x1.b3f02a0e53159p-4", "0x1.f3f8739c24f91p-5", "0x1.389e90cf2865cp-5",
                         "0x1.b7292ecab2ed4p-7", "0x1.b6d6a044442fcp-8"),
    "limits_load": ("0x1.f1ba34d969d51p-2", "0x1.0d5a51a3666dbp-2", "0x1.13c5671b38485p-2",
                    "0x1.12f09748b69dbp-2", "0x1.132f876515433p-2"),
}  # fmt: skip
CONFIGS = {
    "tanh": {},
    "sign": {"friction": "sign"},
    "current_position": {"operator": "current", "coulomb_argument": "position"},
    "limits_load": {"torque_limits": (0.8, 0.3), "load_torque": (0.05, -0.02)},
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_kernel_reproduces_the_pre_speedup_kernel(name):
    res = ILCSimulator(**CONFIGS[name]).run(PAPER_GAINS, 5)
    expected = np.array([float.fromhex(x) for x in PINNED[name]])
    np.testing.assert_allclose(res.e_max, expected, rtol=1e-12, atol=0)
    if name == "limits_load":
        np.testing.assert_array_equal(res.n_torque_violations, [481, 477, 476, 474, 473])


@pytest.mark.skipif(not Path(DEFAULT_PROBE).is_file(), reason="no speed probe next to the repo")
def test_kernel_computes_the_probes_trial():
    probe = load_probe(DEFAULT_PROBE)
    e_probe = probe.run(*map(float, PAPER_GAINS), 9, 1001, 0.01)
    res = ILCSimulator().run(PAPER_GAINS, 10)
    np.testing.assert_allclose(res.e_max, e_probe, rtol=1e-10, atol=0)


def test_bench_reports_every_candidate_side_by_side(capsys):
    cfg = BenchConfig(n_samples=101, n_trials=2, batch=2, repeats=1, reference_trials=1)
    res = bench_simulator(cfg)
    rates = {"kernel_single_trials_per_s", "kernel_batched_trials_per_s", "run_ilc_trials_per_s"}
    assert rates <= set(res)
    assert all(res[k] > 0 for k in rates)
    if Path(DEFAULT_PROBE).is_file():
        assert {"probe_trials_per_s", "single_over_probe", "batched_over_probe"} <= set(res)
        assert res["probe_max_rel_diff_e_max"] < 1e-9
    no_probe = bench_simulator(BenchConfig(**{**cfg.__dict__, "probe": ""}))
    assert "probe_trials_per_s" not in no_probe
    assert "probe: skipped" in capsys.readouterr().out
