"""Light-field disparity (paper §3.1): sparse structure-tensor D_s, dense priors D_d, their affine
fusion, and the object's point cloud. Conventions: docs/conventions.md ("Disparity and depth").

Main entry points:

* :func:`structure_tensor_disparity` — D_s with coherence confidence (threshold it for the sparse map).
* :func:`dense_disparity` — the weight-free dense map (plane sweep), the default prior D_d.
* :func:`dense_prior` — D_d by name: "plane-sweep", "sensor", "depth-anything".
* :func:`fuse_disparity` / :func:`fit_affine` — D_s ≈ α·D_d + β on a band around the object.
* :func:`object_point_cloud` — the coloured object cloud in the centre camera frame.
"""

from .evaluation import badpix, box_surface_distance, coverage_metrics, mesh_surface_distance, mse_x100
from .fusion import AffineFit, FusionConfig, fit_affine, fuse_disparity, fusion_region
from .plane_sweep import PlaneSweepConfig, dense_disparity, plane_sweep_disparity
from .pointcloud import (PointCloudConfig, PointCloudResult, disparity_to_depth, object_point_cloud,
                         reflection_depth_band, remove_outliers, resolve_mask, unproject)
from .prior import (DepthAnythingConfig, dense_prior, depth_anything_disparity, disparity_offset,
                    export_depth_anything_onnx, sensor_disparity)
from .result import DisparityResult
from .structure_tensor import StructureTensorConfig, estimate_disparity_range, structure_tensor_disparity

__all__ = [
    "DisparityResult", "StructureTensorConfig", "structure_tensor_disparity", "estimate_disparity_range",
    "PlaneSweepConfig", "plane_sweep_disparity", "dense_disparity", "DepthAnythingConfig", "dense_prior",
    "depth_anything_disparity", "sensor_disparity", "export_depth_anything_onnx", "disparity_offset",
    "FusionConfig", "AffineFit", "fit_affine", "fuse_disparity", "fusion_region", "PointCloudConfig",
    "PointCloudResult", "object_point_cloud", "unproject", "disparity_to_depth", "reflection_depth_band",
    "remove_outliers", "resolve_mask",
    "mse_x100", "badpix", "coverage_metrics", "box_surface_distance", "mesh_surface_distance",
]
