"""The rig's geometry: cameras and projector (:mod:`sim.geometry.cameras`), the calibrated rig
(:mod:`sim.geometry.rig`), rig files (:mod:`sim.geometry.rig_files`), the depth formula
(:mod:`sim.geometry.depth`) and rectification (:mod:`sim.geometry.rectification`). Frames and
conventions: ``docs/rig.md``."""

from sim.geometry.cameras import Camera, Projector, yaw_rotation
from sim.geometry.depth import depth_to_disparity, disparity_to_depth
from sim.geometry.rig import Rig
from sim.geometry.rig_files import RigFileError

__all__ = ["Camera", "Projector", "Rig", "RigFileError", "depth_to_disparity",
           "disparity_to_depth", "yaw_rotation"]
