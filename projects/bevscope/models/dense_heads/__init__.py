from .bev_det import (bev_grid, check_det_classes, det_class_names,
                      det_loss_terms, fit_det_head)

__all__ = [
    'bev_grid', 'fit_det_head', 'det_class_names', 'check_det_classes',
    'det_loss_terms'
]
