"""The scalar-only digital kernel reproduces the array-based kernel it replaced.

The pinned values are e_l^max (l = 0..2), the peak torques and the violation counts
of the digital kernel before the scalar rewrite, at 250 Hz (1,572 samples) with the
ridge gains. They were reproduced bit for bit on the machine they were taken on (a
harness also compared y, q, tau, u_next, stats and status byte for byte over about
2,600 option combinations); a different libm may move the last bits, hence 1e-12.
"""

import numpy as np
import pytest

from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.learning_run import LearningRun

RIDGE = (3000.0, 80.0, 3000.0, 40.0)
OFFSET = (0.9e-5, 1.7e-5)  # [rad] encoder zero offsets within one count

CONFIGS = {
    "default": {},
    "ideal": {"feedback_delay": 0, "encoder_counts": 0, "velocity": "ideal",
              "velocity_cutoff": 0.0, "q_filter_cutoff": 0.0, "torque_limits": None},
    "delay3_sub4_sign": {"feedback_delay": 3, "substeps": 4, "friction": "sign"},
    "coarse_raw_limits_load": {"encoder_counts": 2**10, "velocity_cutoff": 0.0,
                               "joint_limits": ((-0.5, 0.5), (-0.3, 0.3)),
                               "load_torque": (0.05, -0.02)},
}  # fmt: skip
PINNED = {
    "default": (
        ("0x1.ab39ee1e44faep-12", "0x1.014b4f7108dd8p-12", "0x1.816c266cde0a7p-12"),
        (1.8373907904757483, 1.8649114450178363, 2.146560269009397), (0, 0, 1), (0, 0, 0),
    ),
    "ideal": (
        ("0x1.6d3db9162404fp-12", "0x1.1901b22478358p-14", "0x1.79a55564466fep-16"),
        (1.1837230025667211, 1.1969680140564407, 1.1900781568042553), (0, 0, 0), (0, 0, 0),
    ),
    "delay3_sub4_sign": (
        ("0x1.5b679f3f58dd1p-8", "0x1.0a9687321c3a4p-6", "0x1.35045547e3ea2p-6"),
        (9.546470472259733, 15.48922886683532, 20.413311781355652), (1181, 1369, 1442),
        (0, 0, 0),
    ),
    "coarse_raw_limits_load": (
        ("0x1.c6c60b9d82f56p-4", "0x1.4b3d826b6ee3cp-4", "0x1.9e5798b3491e3p-4"),
        (180.44619782792918, 179.07362642446196, 197.38991627021602), (1548, 1558, 1559),
        (993, 973, 954),
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_digital_kernel_reproduces_the_array_kernel(name):
    res = DigitalSimulator(sample_rate=250.0, **CONFIGS[name]).run(RIDGE, 3, encoder_offset=OFFSET)
    e_max, u_peak, n_torque, n_joint = PINNED[name]
    np.testing.assert_allclose(res.e_max, [float.fromhex(x) for x in e_max], rtol=1e-12, atol=0)
    np.testing.assert_allclose(res.u_peak, u_peak, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(res.n_torque_violations, n_torque)
    np.testing.assert_array_equal(res.n_joint_violations, n_joint)


# stats[:, 0] and status of two runs (ridge gains, extreme gains) over three trials,
# then sum |u_1| of run 0: noise, gravity, delay 3 and 4 substeps through trial_batch
PINNED_BATCH = (
    "0x1.55b34c1223bd4p-7", "0x1.2c5fb93438cdfp-3", "0x0.0p+0", "0x0.0p+0",
    "0x1.2558cec796958p-6", "0x1.cb5996939002bp-4", "0x0.0p+0", "0x0.0p+0",
    "0x1.d77adb9b27bddp-6", "0x1.7b0aa7fe4dd1fp-3", "0x0.0p+0", "0x0.0p+0",
)  # fmt: skip
PINNED_BATCH_U = "0x1.0c3c5c41ee5fep+12"


def test_batched_noisy_gravity_trials_reproduce_the_array_kernel():
    sim = DigitalSimulator(sample_rate=250.0, substeps=4, feedback_delay=3)
    lr = LearningRun(sim, 2, noise=True)
    lr.pt[:, 7:9], lr.pe[:, 7:9] = (0.3, 0.1), (0.25, 0.12)  # gravity (vertical arm)
    lr.noise[:] = np.random.default_rng(0).normal(0.0, 2e-5, lr.noise.shape)
    lr.offset[:] = OFFSET
    gains = np.array([RIDGE, (1e5, 1e3, 1e5, 5e3)])
    got = []
    for _ in range(3):
        lr.trial(gains)
        got += [*lr.stats[:, 0], *lr.status.astype(float)]
    np.testing.assert_allclose(got, [float.fromhex(x) for x in PINNED_BATCH], rtol=1e-12, atol=0)
    u_sum = float(np.abs(lr.u[0]).sum())
    assert u_sum == pytest.approx(float.fromhex(PINNED_BATCH_U), rel=1e-12)
    one = LearningRun(sim, 1, noise=True)  # a batch gives its runs' numbers bit for bit
    one.pt[:], one.pe[:], one.noise[:], one.offset[:] = lr.pt[0], lr.pe[0], lr.noise[0], OFFSET
    for _ in range(3):
        one.trial(gains[:1])
    assert one.u[0].tobytes() == lr.u[0].tobytes()
