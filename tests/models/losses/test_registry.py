"""Every loss builds from mmdet3d's MODELS registry with its defaults."""
import pytest
from mmdet3d.registry import MODELS

import projects.bevscope  # noqa: F401  (registers the modules)


@pytest.mark.parametrize('name, weight', [('PhotometricLoss', 1.0),
                                          ('AdaptivePhotometricLoss', 1.0),
                                          ('SmoothnessLoss', 1e-3),
                                          ('PoseConsistencyLoss', 1e-4),
                                          ('DepthConsistencyLoss', 1e-4)])
def test_builds_with_paper_weights(name, weight):
    loss = MODELS.build(dict(type=name))
    assert type(loss).__name__ == name
    assert loss.loss_weight == weight
