"""``ilc-gym reproduce``: the paper's figures, numbers and readings, and their report."""
