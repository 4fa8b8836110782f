"""The simulators: the compiled trial kernels (continuous, eq. 10, and sampled-data),
their configurations, the scipy references and the learning run. Plain arrays; no
Gymnasium."""
