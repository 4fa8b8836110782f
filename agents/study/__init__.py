"""Studies over the tuners: ``ilc-gym tune``, ``compare``, ``ladder``, ``headroom``,
``sensitivity``, ``rl-search`` and ``study``, their statistics and their one job store."""
