"""Pure functions of the depth evaluation protocol.

:class:`~projects.bevscope.evaluation.SurroundDepthMetric` composes them:
map the sparse ground-truth pixels into the network input
(:func:`pixels_to_input`), read the prediction there bilinearly
(:func:`sample_depth`), both in :func:`match_lidar`, scale
(:func:`median_ratio`, :func:`scale_depth`) and score
(:func:`compute_depth_errors`); ``tools/infer.py``'s error map reads the
same matching (:func:`lidar_abs_rel`).
"""
from typing import Dict, Sequence, Union

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

ArrayLike = Union[np.ndarray, Tensor]

#: Metric names in the order of the paper's Table 1 (plus RMSE log).
DEPTH_METRICS = ('abs_rel', 'sq_rel', 'rmse', 'rmse_log', 'a1', 'a2', 'a3')


def compute_depth_errors(gt: ArrayLike, pred: ArrayLike) -> Dict[str, float]:
    """Standard depth errors between matching ground-truth and predicted
    depths.

    With ``d`` the ground truth and ``p`` the prediction (metres):
    ``abs_rel = mean(|d - p| / d)``, ``sq_rel = mean((d - p)^2 / d)``,
    ``rmse = sqrt(mean((d - p)^2))``,
    ``rmse_log = sqrt(mean((log d - log p)^2))`` and
    ``a_k = mean(max(d / p, p / d) < 1.25^k)`` for k = 1, 2, 3.

    Sq Rel is the definition of Eigen et al., Monodepth2, SurroundDepth and
    every method of the paper's Table 1. The paper's appendix prints
    ``mean(((d - p) / d)^2)`` instead, which is not comparable with the
    numbers in its own tables, so it is not used here.

    Args:
        gt (np.ndarray | Tensor): Ground-truth depths, shape (M,), > 0.
        pred (np.ndarray | Tensor): Predicted depths at the same points,
            shape (M,), > 0.

    Returns:
        dict[str, float]: One value per name in :data:`DEPTH_METRICS`.
    """
    gt = _as_float64(gt)
    pred = _as_float64(pred)
    if gt.ndim != 1 or gt.shape != pred.shape:
        raise ValueError('compute_depth_errors expects two 1-D arrays of the '
                         f'same length, got gt {gt.shape} and pred '
                         f'{pred.shape}')
    if gt.size == 0:
        raise ValueError('compute_depth_errors got no points')
    if not (np.all(np.isfinite(gt)) and np.all(gt > 0)
            and np.all(np.isfinite(pred)) and np.all(pred > 0)):
        raise ValueError('compute_depth_errors expects finite, positive '
                         'depths in both gt and pred')
    diff = gt - pred
    thresh = np.maximum(gt / pred, pred / gt)
    return dict(
        abs_rel=float(np.mean(np.abs(diff) / gt)),
        sq_rel=float(np.mean(diff**2 / gt)),
        rmse=float(np.sqrt(np.mean(diff**2))),
        rmse_log=float(np.sqrt(np.mean((np.log(gt) - np.log(pred))**2))),
        a1=float(np.mean(thresh < 1.25)),
        a2=float(np.mean(thresh < 1.25**2)),
        a3=float(np.mean(thresh < 1.25**3)))


def median_ratio(gt: ArrayLike, pred: ArrayLike) -> float:
    """Per-image median scaling factor ``median(gt) / median(pred)``.

    Args:
        gt (np.ndarray | Tensor): Ground-truth depths of one image, (M,).
        pred (np.ndarray | Tensor): Predicted depths at the same points, (M,).

    Returns:
        float: The factor that multiplies ``pred``.
    """
    return float(np.median(_as_float64(gt)) / np.median(_as_float64(pred)))


def pixels_to_input(uv: Tensor, img_aug_matrix: Tensor) -> Tensor:
    """Map original-image pixels into the network input.

    Args:
        uv (Tensor): Pixel coordinates (u, v) in the original image, (M, 2).
        img_aug_matrix (Tensor): Homography (3, 3) mapping an original pixel
            (u, v, 1) to the network-input pixel (resize / crop).

    Returns:
        Tensor: Network-input pixel coordinates (u', v'), (M, 2).
    """
    homo = torch.cat([uv, uv.new_ones(uv.shape[0], 1)], dim=1)
    mapped = homo @ img_aug_matrix.to(uv).T
    return mapped[:, :2] / mapped[:, 2:3]


def sample_depth(depth: Tensor, uv: Tensor) -> Dict[str, Tensor]:
    """Read a depth map bilinearly at sub-pixel locations.

    Pixel (u, v) has its centre at integer u, v (u in [0, W - 1]), the
    convention of ``grid_sample(align_corners=False)``. Reading the input
    -resolution map at the mapped GT pixels equals upsampling it to the
    original size with ``F.interpolate(mode='bilinear',
    align_corners=False)`` and reading there, when ``img_aug_matrix``
    maps pixel centres to pixel centres; it costs M reads instead of a
    full-size map per camera.

    Args:
        depth (Tensor): Depth map, (H, W).
        uv (Tensor): Locations (u, v) in ``depth``'s pixel coordinates,
            (M, 2).

    Returns:
        dict: ``depth`` (M,) the bilinear reads (border values beyond the
        outermost pixel centres), and ``inside`` (M,) bool, True where the
        location lies on the image, i.e. within [-0.5, W - 0.5] x
        [-0.5, H - 0.5].
    """
    height, width = depth.shape
    uv = uv.to(depth)
    scale = uv.new_tensor([width, height])
    grid = (2 * uv + 1) / scale - 1
    values = F.grid_sample(
        depth[None, None],
        grid[None, None],
        mode='bilinear',
        padding_mode='border',
        align_corners=False)
    inside = ((uv >= -0.5) & (uv <= scale - 0.5)).all(dim=1)
    return dict(depth=values.reshape(-1), inside=inside)


def match_lidar(depth: Tensor, gt: Tensor, img_aug_matrix: Tensor,
                depth_range: Sequence[float]) -> Dict:
    """The prediction at one camera's LiDAR points, the metric's matching.

    GT points with ``min < depth < max`` are mapped into the network input
    (:func:`pixels_to_input`) and the prediction is read bilinearly there
    (:func:`sample_depth`); points that the crop removed are dropped.

    Args:
        depth (Tensor): (H, W) predicted depth at the network input.
        gt (Tensor): (M, 3) GT points u, v, depth at the original
            resolution, float32.
        img_aug_matrix (Tensor): (3, 3) original -> network-input pixels.
        depth_range (Sequence[float]): Evaluation ``(min, max)`` depth.

    Returns:
        dict: ``num_in_range`` (int), and for the K points kept, float64
        numpy arrays ``gt`` (K,) and ``pred`` (K,) depths, ``uv`` (K, 2)
        original pixels and ``uv_input`` (K, 2) network-input pixels.
    """
    in_range = (gt[:, 2] > depth_range[0]) & (gt[:, 2] < depth_range[1])
    gt = gt[in_range].to(depth.device)
    uv_input = pixels_to_input(gt[:, :2], img_aug_matrix)
    read = sample_depth(depth.float(), uv_input)
    keep = read['inside']
    return dict(
        num_in_range=int(in_range.sum()),
        gt=_as_float64(gt[keep, 2]),
        pred=_as_float64(read['depth'][keep]),
        uv=_as_float64(gt[keep, :2]),
        uv_input=_as_float64(uv_input[keep]))


def scale_depth(pred: np.ndarray, ratio: float,
                depth_range: Sequence[float]) -> np.ndarray:
    """``pred * ratio`` clamped to the evaluation range, as SurroundDepth
    clamps after scaling."""
    return np.clip(pred * ratio, depth_range[0], depth_range[1])


def lidar_abs_rel(depth: Tensor, gt: ArrayLike, img_aug_matrix: ArrayLike,
                  depth_range: Sequence[float]) -> Dict[str, np.ndarray]:
    """Abs Rel of one camera at each of its LiDAR points, median scaled.

    The metric's headline protocol (:func:`match_lidar`, the image's
    :func:`median_ratio`, :func:`scale_depth`) per point instead of
    averaged.

    Args:
        depth (Tensor): (H, W) predicted depth, metres.
        gt (np.ndarray | Tensor): (M, 3) u, v, depth at the original
            resolution.
        img_aug_matrix (np.ndarray | Tensor): (3, 3) original ->
            network-input pixel map.
        depth_range (Sequence[float]): Evaluation ``(min, max)`` depth.

    Returns:
        dict: ``uv`` (K, 2) network-input pixels and ``abs_rel`` (K,).
    """
    gt = torch.as_tensor(np.asarray(gt, dtype=np.float32)).reshape(-1, 3)
    aug = torch.as_tensor(np.asarray(img_aug_matrix, dtype=np.float32))
    match = match_lidar(depth.float().cpu(), gt, aug, depth_range)
    if len(match['gt']) == 0:
        return dict(uv=np.zeros((0, 2)), abs_rel=np.zeros(0))
    pred = scale_depth(match['pred'], median_ratio(match['gt'], match['pred']),
                       depth_range)
    return dict(
        uv=match['uv_input'], abs_rel=np.abs(pred - match['gt']) / match['gt'])


def depth_at_original(depth: Tensor, img_aug_matrix: ArrayLike,
                      ori_shape: Sequence[int]) -> Tensor:
    """The input-resolution prediction read at every original pixel.

    The metric's reading (:func:`pixels_to_input`, then
    :func:`sample_depth`) at all ``H0 x W0`` pixels of the original
    image: for a resize it is bilinear upsampling; pixels that the crop
    removed from the network input get 0 (no depth).

    Args:
        depth (Tensor): (H, W) depth at the network input resolution.
        img_aug_matrix (np.ndarray | Tensor): (3, 3) original -> network
            -input pixel map.
        ori_shape (Sequence[int]): ``(H0, W0)`` of the original image.

    Returns:
        Tensor: (H0, W0) depth, float32, on the CPU.
    """
    height, width = int(ori_shape[0]), int(ori_shape[1])
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float32),
        torch.arange(width, dtype=torch.float32),
        indexing='ij')
    uv = torch.stack([u.reshape(-1), v.reshape(-1)], 1)
    aug = torch.as_tensor(np.asarray(img_aug_matrix, dtype=np.float32))
    read = sample_depth(depth.float().cpu(),
                        pixels_to_input(uv, aug.reshape(3, 3)))
    out = torch.where(read['inside'], read['depth'], torch.zeros(()))
    return out.reshape(height, width)


def _as_float64(values: ArrayLike) -> np.ndarray:
    """A CPU float64 numpy copy of an array or tensor."""
    if isinstance(values, Tensor):
        values = values.detach().cpu().numpy()
    return np.asarray(values, dtype=np.float64)
