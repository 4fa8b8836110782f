"""``ilc-gym bench``: throughput of the kernels, the references and the env layer."""
