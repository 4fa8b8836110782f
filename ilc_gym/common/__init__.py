"""Helpers every layer shares: argument checks, the gain vector, the monotone test, the
command-line error path. They import nothing of ilc_gym, so any layer may use them."""
