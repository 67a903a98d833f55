"""Label visualisation with OpenCV (no matplotlib): BEV renders, difference maps against GT,
camera-mask overlays and a software-rendered 3D voxel view; every render is a BGR ``uint8`` image.

BEV orientation: x forward is up, y left is left (see :mod:`shelfocc.vis.bev`).
"""
from shelfocc.vis.bev import diff_categories, grid_to_image, render_bev, render_diff, render_mask_overlay, top_voxels
from shelfocc.vis.compose import class_legend, diff_legend, hstack, save_png, titled, with_legend
from shelfocc.vis.figures import comparison_figure, frame_figures
from shelfocc.vis.palette import DIFF_BGR, DIFF_CATEGORIES, OCC3D_PALETTE_BGR, OCC3D_PALETTE_RGB
from shelfocc.vis.voxel3d import OrthoView, fit_view, render_voxels_3d

__all__ = [
    'diff_categories', 'grid_to_image', 'render_bev', 'render_diff', 'render_mask_overlay', 'top_voxels',
    'class_legend', 'diff_legend', 'hstack', 'save_png', 'titled', 'with_legend',
    'comparison_figure', 'frame_figures',
    'DIFF_BGR', 'DIFF_CATEGORIES', 'OCC3D_PALETTE_BGR', 'OCC3D_PALETTE_RGB',
    'OrthoView', 'fit_view', 'render_voxels_3d',
]
