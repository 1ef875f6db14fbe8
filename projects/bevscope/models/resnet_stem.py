"""An mmdet ResNet read with its stem feature.

A Monodepth2 decoder needs the stride-2 feature before the max-pool, which
mmdet's ``ResNet.forward`` does not return (its ``out_indices`` name
stages only), so the detector runs the ResNet's parts itself.
"""
from typing import List, Tuple

from torch import Tensor, nn


def resnet_channels(backbone: nn.Module) -> Tuple[int, List[int]]:
    """Channels of the stem and of each stage of an mmdet ResNet.

    Args:
        backbone (nn.Module): An mmdet ``ResNet``.

    Returns:
        tuple[int, list[int]]: The stem's channels and each stage's.

    Raises:
        TypeError: For another backbone.
    """
    bb = backbone
    if not all(
            hasattr(bb, a)
            for a in ('res_layers', 'maxpool', 'block', 'stem_channels')):
        raise TypeError(f'BEVScope needs an mmdet ResNet backbone (stem '
                        f'feature at stride 2), got {type(bb).__name__}')
    stages = [
        bb.base_channels * 2**i * bb.block.expansion
        for i in range(len(bb.res_layers))
    ]
    return bb.stem_channels, stages


def resnet_features(backbone: nn.Module, x: Tensor) -> List[Tensor]:
    """Run an mmdet ResNet keeping the stem feature.

    Args:
        backbone (nn.Module): An mmdet ``ResNet``
            (:func:`resnet_channels` accepts it).
        x (Tensor): Images, (M, 3, H, W).

    Returns:
        list[Tensor]: Stem feature (stride 2) and every stage output
        (strides 4..32), finest first.
    """
    bb = backbone
    if bb.deep_stem:
        x = bb.stem(x)
    else:
        x = bb.relu(bb.norm1(bb.conv1(x)))
    feats = [x]
    x = bb.maxpool(x)
    for name in bb.res_layers:
        x = getattr(bb, name)(x)
        feats.append(x)
    return feats
