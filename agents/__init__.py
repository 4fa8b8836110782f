"""Tuning policies for TT3000ILC-v0 and their comparison (one protocol: agents.tuners.protocol)."""
