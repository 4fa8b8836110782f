"""The simulators: the compiled trial kernels (continuous, eq. 10, and sampled-data),
their configurations, the scipy references, the learning run and the process's trial
ledger (:mod:`ilc_gym.sim.ledger`, every trial the kernels run). Plain arrays; no
Gymnasium."""
