"""What every analysis of a shipped sweep does first: read the sweep's summary and rows, refuse an
empty result, pick the output folder."""

from __future__ import annotations

from pathlib import Path


def _analysis_inputs(folder, out, analyse, is_empty, missing: str):
    """(the sweep's name, ``analyse(rows)``, the output folder) of the sweep in ``folder``;
    ``out`` defaults to ``folder/analysis``. ValueError ``folder: missing`` when
    ``is_empty(result)``."""
    from experiments.harness.sweep_rows import read_rows, read_summary

    summary = read_summary(folder)
    result = analyse(read_rows(folder))
    if is_empty(result):
        raise ValueError(f"{folder}: {missing}")
    return summary["name"], result, Path(out) if out is not None else Path(folder) / "analysis"
