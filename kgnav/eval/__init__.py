"""Metrics (official definitions) and batched scoring."""
