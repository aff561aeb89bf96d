"""Cost maps and the area map, without torch.

Grid geometry, the risk-aware cost (Eq. 1), the link-sized compact map and its pacing, camera
projection, poses and fusion (with a compiled C core).
"""

from __future__ import annotations

from riskaware_nav.maps.compact import (
    COMPRESSIONS,
    CompactLayers,
    CompactMapError,
    compact_cost,
    cost_error_bound,
    decode_layers,
    encode_layers,
)
from riskaware_nav.maps.costmap import (
    CostMapError,
    cvar_cost,
    expected_cost,
    risk_aware_cost,
)
from riskaware_nav.maps.fusion import (
    FUSION_RULES,
    FusedLayers,
    FusedMap,
    FusionError,
    bytes_per_cell,
)
from riskaware_nav.maps.grid import (
    GeometryError,
    MapGeometry,
    OffMapError,
    cell_centre,
    check_geometry,
    cost_to_occupancy,
    grid_to_image,
    image_to_grid,
    occupancy_to_cost,
    path_poses,
    point_to_pixel,
)
from riskaware_nav.maps.pacing import LinkPacer, PacingError
from riskaware_nav.maps.poses import (
    NoPoseError,
    PoseBuffer,
    PoseJumpError,
    PoseSample,
)
from riskaware_nav.maps.projection import (
    CameraModel,
    CameraPose,
    GroundView,
    OutsideAreaError,
    PoseError,
    Projection,
    ProjectionError,
    camera_model,
    camera_pose,
    ground_homography,
    image_to_ground,
    mounted_pose,
    project_layers,
    view_ground,
)

__all__ = [
    'COMPRESSIONS',
    'FUSION_RULES',
    'CameraModel',
    'CameraPose',
    'CompactLayers',
    'CompactMapError',
    'CostMapError',
    'FusedLayers',
    'FusedMap',
    'FusionError',
    'GeometryError',
    'GroundView',
    'LinkPacer',
    'MapGeometry',
    'NoPoseError',
    'OffMapError',
    'OutsideAreaError',
    'PacingError',
    'PoseBuffer',
    'PoseError',
    'PoseJumpError',
    'PoseSample',
    'Projection',
    'ProjectionError',
    'bytes_per_cell',
    'camera_model',
    'camera_pose',
    'cell_centre',
    'check_geometry',
    'compact_cost',
    'cost_error_bound',
    'cost_to_occupancy',
    'cvar_cost',
    'decode_layers',
    'encode_layers',
    'expected_cost',
    'grid_to_image',
    'ground_homography',
    'image_to_grid',
    'image_to_ground',
    'mounted_pose',
    'occupancy_to_cost',
    'path_poses',
    'point_to_pixel',
    'project_layers',
    'risk_aware_cost',
    'view_ground',
]
