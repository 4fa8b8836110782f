"""The batch-inner SIMD kernel of the digital task (kernel="simd").

Its vector math is within the stated ulp of libm, a run gives the same bits at every
batch size and split of the batch, a diverged lane leaves the others untouched, and
the results agree with the default kernel within the tolerance the docs state
(relative difference in e_l^max below 1e-6; measured: below 1e-9 at the ridge gains,
experiments/results/simd_agreement.md).
"""

import math

import gymnasium as gym
import llvmlite.binding as llvm
import numba
import numpy as np
import pytest
from numba import njit

import ilc_gym  # noqa: F401  (registers the env ids)
from ilc_gym.sim import digital_kernel, digital_simd, vecmath
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.learning_run import LearningRun

RIDGE = (3000.0, 80.0, 3000.0, 40.0)
#: relative difference in e_l^max allowed between the two kernels (docs/performance.md)
E_MAX_RTOL = 1e-6


@njit(error_model="numpy")
def _apply(x, s, c, t):
    for i in range(x.shape[0]):
        s[i], c[i] = vecmath.sincos(x[i])
        t[i] = vecmath.tanh(x[i])


def _ulp_error(got, ref):
    ref = np.asarray(ref)
    return float(np.max(np.abs(got - ref) / np.spacing(np.abs(ref))))


def _vector_math(x):
    s, c, t = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    _apply(x, s, c, t)
    return s, c, t


@pytest.mark.parametrize("half_width", [1e-6, 4.0, 1e3, vecmath.SINCOS_RANGE])
def test_sincos_is_within_the_stated_ulp_of_libm(half_width):
    x = np.random.default_rng(1).uniform(-half_width, half_width, 100_000)
    x[:4] = (0.0, math.pi / 2, math.pi, -3 * math.pi / 2)  # at the quadrant edges
    s, c, _ = _vector_math(x)
    assert _ulp_error(s, [math.sin(v) for v in x]) <= vecmath.SINCOS_ULP
    assert _ulp_error(c, [math.cos(v) for v in x]) <= vecmath.SINCOS_ULP


@pytest.mark.parametrize("half_width", [1e-12, 1e-3, 1.2, 25.0])
def test_tanh_is_within_the_stated_ulp_of_libm(half_width):
    x = np.random.default_rng(2).uniform(-half_width, half_width, 100_000)
    _, _, t = _vector_math(x)
    assert _ulp_error(t, [math.tanh(v) for v in x]) <= vecmath.TANH_ULP


def test_tanh_saturates_and_passes_nan_and_zero():
    x = np.array([19.1, -19.1, 40.0, math.inf, -math.inf, math.nan, 0.0, 1e-300])
    _, _, t = _vector_math(x)
    np.testing.assert_array_equal(t[:5], [1.0, -1.0, 1.0, 1.0, -1.0])
    assert math.isnan(t[5])
    assert t[6] == 0.0 and t[7] == 1e-300


def _sim(**kw):
    return DigitalSimulator(sample_rate=100.0, velocity_cutoff=20.0, q_filter_cutoff=5.0, **kw)


def _inputs(sim, nb, seed=0):
    """Per-run gains, encoder offsets and limits around the ridge; run 5 diverges (no
    torque limit, gains at the top of the box)."""
    rng = np.random.default_rng(seed)
    gains = np.asarray(RIDGE) * rng.uniform(0.3, 3.0, (nb, 4))
    ext = np.repeat(sim.ext[None], nb, axis=0)
    if nb > 5:
        gains[5] = (1e5, 1e5, 1e5, 1e5)
        ext[5, :2] = math.inf
    return np.ascontiguousarray(gains), rng.uniform(0.0, sim.resolution, (nb, 2)), ext


def _runs(sim, gains, offsets, ext, n_trials=3, noise=None):
    """(stats, status, u, y) after each trial of the runs ``gains`` in one batch."""
    lr = LearningRun(sim, gains.shape[0], noise=noise is not None)
    lr.offset[:] = offsets
    lr.ext[:] = ext
    if noise is not None:
        lr.noise[:] = noise
    out = []
    for _ in range(n_trials):
        lr.trial(gains)
        out.append((lr.stats.copy(), lr.status.copy(), lr.u.copy(), lr.y.copy()))
    return out


def _rows(res, idx):
    return [tuple(a[idx] for a in trial) for trial in res]


def _assert_same_bits(a, b):
    for ta, tb in zip(a, b, strict=True):
        for x, y in zip(ta, tb, strict=True):
            np.testing.assert_array_equal(x, y)


def test_simd_runs_give_the_same_bits_at_any_batch_size_and_split():
    sim = _sim(kernel="simd")
    gains, offsets, ext = _inputs(sim, 16)
    noise = np.random.default_rng(3).normal(0.0, 1e-5, (16, sim.n_samples, 4))
    full = _runs(sim, gains, offsets, ext, noise=noise)
    assert full[0][1][5] == 1  # a diverging run among them
    for nb in (1, 3, 4, 7):  # small batches, partial blocks, the single run
        for start in (0, 5, 16 - nb):
            sl = slice(start, start + nb)
            part = _runs(sim, gains[sl], offsets[sl], ext[sl], noise=noise[sl])
            _assert_same_bits(part, _rows(full, sl))
    # one thread: other block sizes (7 runs: one block of 8 lanes, not two of 4)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one = _runs(sim, gains[:7], offsets[:7], ext[:7], noise=noise[:7])
    finally:
        numba.set_num_threads(threads)
    _assert_same_bits(one, _rows(full, slice(0, 7)))
    # another split: the runs in reverse order, so each sits in another lane and block
    r = slice(None, None, -1)
    rev = _runs(sim, *(np.ascontiguousarray(a[r]) for a in (gains, offsets, ext)),
                noise=np.ascontiguousarray(noise[r]))  # fmt: skip
    _assert_same_bits(rev, _rows(full, r))


def test_a_diverged_lane_is_reported_and_leaves_the_others_untouched():
    sim = _sim(kernel="simd")
    gains, offsets, ext = _inputs(sim, 7)
    res = _runs(sim, gains, offsets, ext)
    stats, status, u, _ = res[0]
    assert status[5] == 1 and np.all(np.delete(status, 5) == 0)
    np.testing.assert_array_equal(stats[5, :4], sim.divergence_bound)
    np.testing.assert_array_equal(stats[5, 4:], 0.0)
    assert np.all(np.isfinite(stats)) and np.all(u[5] == 0.0)
    alone = _runs(sim, *(np.delete(a, 5, axis=0) for a in (gains, offsets, ext)))
    _assert_same_bits([tuple(np.delete(a, 5, axis=0) for a in t) for t in res], alone)


def test_simd_agrees_with_the_default_kernel():
    args = _inputs(_sim(), 12, seed=4)
    simd = _runs(_sim(kernel="simd"), *args, n_trials=4)
    default = _runs(_sim(), *args, n_trials=4)
    for (s1, st1, _, _), (s2, st2, _, _) in zip(simd, default, strict=True):
        np.testing.assert_array_equal(st1, st2)
        np.testing.assert_allclose(s1[:, 0], s2[:, 0], rtol=E_MAX_RTOL, atol=0)


def test_the_single_trial_api_runs_the_same_lane_code():
    sim = _sim(kernel="simd")
    gains, offsets, ext = _inputs(sim, 1, seed=6)
    res, _, u_next, y = sim.trial(np.zeros((sim.n_samples, 2)), None, gains[0],
                                  encoder_offset=offsets[0])  # fmt: skip
    stats, status, u, y_run = _runs(sim, gains, offsets, ext, n_trials=1)[0]
    assert res.e_max == stats[0, 0] and not res.diverged and status[0] == 0
    np.testing.assert_array_equal(u_next, u[0])
    np.testing.assert_array_equal(y, y_run[0])


def test_gravity_is_selected_per_lane():
    """A run without gravity gets the same bits in a batch with gravity as alone."""
    kw = {"plant": "vertical2link_standard", "model": "vertical2link_estimated"}
    grav, flat = _sim(kernel="simd", **kw), _sim(kernel="simd")
    gains, offsets, ext = _inputs(flat, 3, seed=5)
    lr = LearningRun(grav, 3)
    lr.pt[1], lr.pe[1] = flat.pt, flat.pe  # run 1 is the horizontal arm
    lr.x0[1] = flat.x0
    lr.offset[:] = offsets
    lr.trial(gains)
    assert digital_simd.has_gravity(lr.pt, lr.pe)
    alone = _runs(flat, gains[1:2], offsets[1:2], ext[1:2], n_trials=1)[0]
    np.testing.assert_array_equal(lr.stats[1:2], alone[0])
    np.testing.assert_array_equal(lr.u[1:2], alone[2])
    ref = _runs(_sim(**kw), gains[[0, 2]], offsets[[0, 2]], ext[[0, 2]], n_trials=1)[0]
    np.testing.assert_allclose(lr.stats[[0, 2], 0], ref[0][:, 0], rtol=E_MAX_RTOL)


def test_blocks_are_whole_registers_and_one_per_thread_where_possible():
    assert [digital_simd.block_size(nb, 2) for nb in (1, 4, 8, 9, 16, 64, 256)] == [
        4, 4, 4, 8, 8, 8, 8,
    ]  # fmt: skip
    assert digital_simd.block_size(16, 1) == digital_simd.LANES


def test_the_kernel_option_is_validated():
    with pytest.raises(ValueError, match=r"^kernel must be one of \('default', 'simd'\)"):
        DigitalSimulator(kernel="fast")
    with pytest.raises(ValueError, match="kernel needs controller='digital'"):
        gym.make("TT3000ILC-v0", kernel="simd")
    assert DigitalSimulator().kernel == "default"


def test_the_environment_variable_picks_the_kernel(monkeypatch):
    monkeypatch.setenv("ILC_GYM_KERNEL", "simd")
    assert DigitalSimulator().kernel == "simd"
    assert DigitalSimulator(kernel="default").kernel == "default"  # the kwarg wins
    monkeypatch.setenv("ILC_GYM_KERNEL", "avx")
    with pytest.raises(ValueError, match=r"^ILC_GYM_KERNEL must be one of"):
        DigitalSimulator()


def test_make_vec_with_kernel_simd_runs_the_simd_kernel(monkeypatch):
    calls = {"simd": 0, "default": 0}
    simd_batch, default_batch = digital_simd.trial_batch, digital_kernel.trial_batch

    def count(name, fn):
        def wrapped(*args):
            calls[name] += 1
            return fn(*args)

        return wrapped

    monkeypatch.setattr(digital_simd, "trial_batch", count("simd", simd_batch))
    monkeypatch.setattr(digital_kernel, "trial_batch", count("default", default_batch))
    venv = gym.make_vec(
        "TT3000DigitalILC-v0", num_envs=3, kernel="simd", sample_rate=100.0,
        velocity_cutoff=20.0, q_filter_cutoff=5.0,
    )  # fmt: skip
    venv.reset(seed=0)
    venv.step(np.zeros((3, 4), np.float32))
    venv.close()
    assert calls == {"simd": 1, "default": 0}


def test_bench_compare_kernels_writes_both_kernels_side_by_side(tmp_path, capsys):
    from ilc_gym.bench.cli import main

    md, js = tmp_path / "k.md", tmp_path / "k.json"
    argv = ["--no-simulator", "--no-env", "--compare-kernels", "--sizes", "2", "--n-trials", "2",
            "--repeats", "1", "--md", str(md), "--json", str(js)]  # fmt: skip
    assert main(argv) == 0
    text = md.read_text()
    assert "| default | 2 |" in text and "| simd | 2 |" in text and "Made by `ilc-gym bench" in text


@pytest.mark.skipif(
    "avx2" not in llvm.get_host_cpu_features().flatten(),
    reason="the packed-instruction check is for AVX2 hosts",
)
def test_the_rk4_lane_loop_compiles_to_packed_avx2_instructions():
    """LLVM vectorizes the lane loop (4 doubles per ymm register), not only unrolls it."""

    @njit(error_model="numpy")  # not cached: numba shows no assembly of cached code
    def hold(S, nw, hs):
        digital_simd._hold_lanes(S, nw, hs, False, False)

    S = np.zeros(digital_simd._N_SLOTS * digital_simd.LANES)
    hold(S, 8, 1e-3)
    asm = hold.inspect_asm(hold.signatures[0])
    packed = [ln for ln in asm.splitlines() if "ymm" in ln and ("vmulpd" in ln or "vdivpd" in ln)]
    assert len(packed) > 100
