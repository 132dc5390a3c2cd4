"""Peer trackers a user would otherwise pick, run by the same loop as the method (lift_nb.harness):

* ``icp`` — Open3D point-to-plane ICP on the masked depth,
* ``colored-icp`` — Open3D colored ICP (Park et al. 2017),
* ``rgbd-odometry`` — Open3D hybrid RGB-D odometry on the object-masked frames,
* ``cv-odometry`` — OpenCV 5 ``cv2.Odometry`` (RGB-D) on the object-masked frames.

All take the centre view, the sequence's depth (``depth/`` or ``depth_gt/``) and the object mask,
start from the ground-truth first pose and track frame to frame with a constant-velocity prediction
(see common.py). Importing this package registers them; open3d and cv2 load on first use.
"""

from .common import Observation, PeerConfig, PeerTracker, observe
from .odometry import Open3dRgbdOdometry, OpenCvOdometry, OdometryConfig
from .open3d_icp import ColoredIcpTracker, IcpConfig, IcpTracker

__all__ = ["Observation", "PeerConfig", "PeerTracker", "observe", "IcpConfig", "IcpTracker", "ColoredIcpTracker",
           "OdometryConfig", "Open3dRgbdOdometry", "OpenCvOdometry"]
