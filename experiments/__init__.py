"""Metrics against ground truth, the paper's reproduction, benchmarks, figures and the CLI."""
