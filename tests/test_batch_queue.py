"""The batched kernels' work queue: every run is claimed once, by whichever thread is free.

``trial_batch`` and ``run_batch`` (continuous and digital) let each worker thread
claim the next run with an atomic counter (:func:`ilc_gym.sim.kernel_parts._fetch_add`) instead
of taking a fixed half of the batch. That the results stay those of the single-run
kernel bit for bit is tested in tests/test_digital_bits.py (batched cases with a
diverging run) and tests/test_simulator.py (batch equals serial).
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from numba import njit, prange

from ilc_gym.sim.kernel_parts import _fetch_add


@njit(parallel=True)
def _drain(n, hits, owner, cost, claimed):
    """The batched kernels' loop shape: each iteration claims items until none are left;
    item b spins ``cost[b]`` steps and records the thread that ran it."""
    for _ in prange(n):
        b = _fetch_add(claimed)
        while b < n:
            hits[b] += 1
            owner[b] = numba.get_thread_id()
            x = 0.0
            for i in range(cost[b]):
                x += 1e-9 * i
            if x < 0.0:  # keeps the spin from being optimized away; never true
                hits[b] = -1
            b = _fetch_add(claimed)


@pytest.mark.parametrize("threads", [1, None])
def test_every_item_is_claimed_exactly_once(threads):
    n = 20_000
    hits = np.zeros(n, np.int64)
    owner = np.full(n, -1, np.int64)
    claimed = np.zeros(1, np.int64)
    before = numba.get_num_threads()
    numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
    try:
        _drain(n, hits, owner, np.zeros(n, np.int64), claimed)
    finally:
        numba.set_num_threads(before)
    assert np.all(hits == 1)
    assert len(set(owner.tolist())) <= (threads or numba.config.NUMBA_NUM_THREADS)
    # every one of the n iterations ends on one claim past the end: n + n in total
    assert claimed[0] == 2 * n


@pytest.mark.skipif(numba.get_num_threads() < 2, reason="needs two worker threads")
def test_a_batch_whose_costly_runs_come_first_is_shared_by_the_threads():
    """A fixed split of the batch would give every costly run (the first half) to the
    first thread; with the queue the other thread takes a share of them."""
    n = 16
    cost = np.where(np.arange(n) < n // 2, 20_000_000, 0).astype(np.int64)  # ~10 ms each
    hits = np.zeros(n, np.int64)
    owner = np.full(n, -1, np.int64)
    _drain(n, hits, owner, cost, np.zeros(1, np.int64))
    assert np.all(hits == 1)
    assert len(set(owner[: n // 2].tolist())) >= 2
