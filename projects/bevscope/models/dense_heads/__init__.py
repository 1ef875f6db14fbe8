from .bev_det import (bev_grid, check_det_classes, det_class_names,
                      det_loss_terms, det_neck_grid, fit_det_head)

__all__ = [
    'bev_grid', 'fit_det_head', 'det_neck_grid', 'det_class_names',
    'check_det_classes', 'det_loss_terms'
]
