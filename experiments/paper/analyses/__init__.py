"""The analyses of the shipped sweeps, one per file: what their rows say about the paper's
claims (``experiments/sweeps/claims.yaml``, ``optics.yaml``: :mod:`.claims`), the projector off
the baseline (``offbaseline.yaml``: :mod:`.offbaseline`), materials (``materials.yaml``:
:mod:`.materials`), structured light (``structured-light.yaml`` and
``interreflection.yaml``: :mod:`.structured_light`) and depth cameras (``depth-error.yaml``,
``depth-cameras.yaml``: :mod:`.depth_cameras`). Each reads the rows of
:func:`experiments.harness.sweep_rows.read_rows` (plain dicts: ``params`` filled in,
``metrics`` {region: scores} with rates as fractions, ``status``); failed points are left out
and counted."""

from experiments.paper.analyses.claims import write_claims_analysis
from experiments.paper.analyses.depth_cameras import (
    write_depth_cameras_analysis,
    write_depth_error_analysis,
)
from experiments.paper.analyses.materials import write_materials_analysis
from experiments.paper.analyses.offbaseline import write_offbaseline_analysis
from experiments.paper.analyses.structured_light import write_structured_light_analysis

__all__ = ["ANALYSES", "write_claims_analysis", "write_depth_cameras_analysis",
           "write_depth_error_analysis", "write_materials_analysis",
           "write_offbaseline_analysis", "write_structured_light_analysis"]

#: name -> the analysis that ``activestereo plot DIR --analysis NAME`` writes
ANALYSES = {"claims": write_claims_analysis, "offbaseline": write_offbaseline_analysis,
            "materials": write_materials_analysis,
            "structured-light": write_structured_light_analysis,
            "depth-error": write_depth_error_analysis,
            "depth-cameras": write_depth_cameras_analysis}
