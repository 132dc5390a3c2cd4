"""Photometric pose refinement: se(3) utilities and joint-rasterisation refinement.

Decisions and the measured numbers behind them: lift_nb/refine/design.md.
"""

from .pose import RefineConfig, RefineResult, apart_loss, joint_loss, refine_relative_pose
from .se3 import se3_exp, se3_log, so3_exp

__all__ = ["RefineConfig", "RefineResult", "apart_loss", "joint_loss", "refine_relative_pose", "se3_exp", "se3_log",
           "so3_exp"]
