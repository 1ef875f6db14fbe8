from .bev_det import (bev_grid, build_det_modules, check_det_classes,
                      det_class_names, det_feats, det_loss_terms, det_losses,
                      det_neck_grid, fit_det_head, init_heatmap_prior,
                      set_box_type)

__all__ = [
    'bev_grid', 'fit_det_head', 'det_neck_grid', 'det_class_names',
    'check_det_classes', 'det_loss_terms', 'build_det_modules', 'det_feats',
    'det_losses', 'set_box_type', 'init_heatmap_prior'
]
