"""Every picture, point cloud and depth file of one predicted sample."""
import os.path as osp
import shutil
from typing import Dict, Optional, Tuple

import cv2
import numpy as np
import torch

from ..evaluation.functional import depth_at_original, lidar_abs_rel
from ..utils.fileio import replace_dir, staging_dir
from .depth_vis import bev_image, depth_panel, error_mosaic, surround_mosaic
from .point_cloud import surround_point_cloud, write_ply


def write_rgb(path: str, img: np.ndarray) -> None:
    """Write an RGB image (PNG), raising if OpenCV cannot."""
    if not cv2.imwrite(path, cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise OSError(f'cannot write {path}')


def box_corners(sample, lidar2ego: np.ndarray) -> Optional[np.ndarray]:
    """BEV corners (K, 4, 2) of the sample's annotated boxes, ego frame.

    K may be 0 (an annotated sample without objects); None where the
    sample has no annotations (``--images``).
    """
    ann = getattr(sample, 'eval_ann_info', None) or {}
    boxes = ann.get('gt_bboxes_3d')
    if boxes is None:
        return None
    if len(boxes) == 0:
        return np.zeros((0, 4, 2))
    corners = boxes.corners.numpy()[:, [4, 7, 3, 0]]  # bottom: front first
    homo = np.concatenate([corners, np.ones(corners.shape[:2] + (1, ))], -1)
    return (homo @ np.asarray(lidar2ego).T)[..., :2]


class SampleWriter:
    """Draws and writes every output of one predicted sample.

    Per sample, a folder of ``depth_<CAM>.png``, ``mosaic.png``,
    ``points.ply``, ``bev.png``, ``error.png`` (where the sample has LiDAR
    ground truth) and ``depth.npz`` (``tools/infer.py`` says what each
    shows), staged under a temporary name and renamed when complete.

    Args:
        out (str): Output folder (exists).
        eval_range (tuple): Depths kept in the point cloud and scored.
        depth_range (tuple): Metres at the two ends of the depth colour
            map. Defaults to (5.0, 80.0).
        cmap (str): Matplotlib colour map. Defaults to 'magma'.
        depth_size (str): Size of the per-camera depth PNGs, 'original'
            (the prediction read at every original pixel, as the metric
            reads it) or 'input'. Defaults to 'original'.
        bev_range (float): Half side of the BEV picture, metres.
            Defaults to 40.0.
        bev_resolution (float): BEV pixels per metre. Defaults to 10.0.
        max_error (float): Abs Rel at the top of the error colour map.
            Defaults to 0.5.
    """

    def __init__(self,
                 out: str,
                 eval_range: Tuple[float, float],
                 depth_range: Tuple[float, float] = (5.0, 80.0),
                 cmap: str = 'magma',
                 depth_size: str = 'original',
                 bev_range: float = 40.0,
                 bev_resolution: float = 10.0,
                 max_error: float = 0.5) -> None:
        if depth_size not in ('original', 'input'):
            raise ValueError(f"depth_size must be 'original' or 'input', got "
                             f'{depth_size!r}')
        self.out = out
        self.eval_range = eval_range
        self.depth_range = depth_range
        self.cmap = cmap
        self.depth_size = depth_size
        self.bev_range = bev_range
        self.bev_resolution = bev_resolution
        self.max_error = max_error

    def __call__(self,
                 sample,
                 images: np.ndarray,
                 name: str,
                 title: str = '') -> Dict:
        """Write the sample's folder; return its files and mosaic.

        Args:
            sample (Det3DDataSample): With ``pred_depth`` and the metainfo.
            images (np.ndarray): (N, H, W, 3) uint8 network-input images.
            name (str): Output folder name.
            title (str): What the pictures show (scene, keyframe, sample,
                checkpoint), written above the mosaic, the BEV and the error
                map. Defaults to ''.

        Returns:
            dict: ``files`` (paths written) and ``mosaic`` (RGB array).
        """
        meta = sample.metainfo
        cams = list(meta['cam_names'])
        depth = sample.pred_depth.depth.float()
        depth_np = depth.cpu().numpy()
        final = osp.join(self.out, name)
        tmp = staging_dir(final)
        try:
            files = {}
            for i, cam in enumerate(cams):
                panel = depth_np[i]
                if self.depth_size == 'original':
                    panel = depth_at_original(depth[i],
                                              meta['img_aug_matrix'][i],
                                              meta['ori_shape']).numpy()
                files[f'depth_{cam}.png'] = depth_panel(
                    panel, self.depth_range, self.cmap)
            dense = getattr(sample, 'gt_dense_depth', None)
            mosaic = surround_mosaic(
                images,
                depth_np,
                cams,
                self.depth_range,
                self.cmap,
                title=title,
                gt_depths=None if dense is None else np.asarray(dense))
            files['mosaic.png'] = mosaic
            ref = np.linalg.inv(
                np.asarray(meta['lidar_ego2global'], np.float64))
            cam2ref = ref @ np.asarray(meta['ego2global'])[:, 0] @ \
                np.asarray(meta['cam2ego'])[:, 0]
            cloud = surround_point_cloud(
                depth, torch.from_numpy(images),
                torch.as_tensor(np.asarray(meta['cam2img'])[:, 0]),
                torch.as_tensor(cam2ref), self.eval_range)
            write_ply(
                osp.join(tmp, 'points.ply'), cloud['xyz'].numpy(),
                cloud['rgb'].numpy())
            files['bev.png'] = bev_image(
                cloud['xyz'].numpy(),
                cloud['rgb'].numpy(),
                extent=self.bev_range,
                pixels_per_metre=self.bev_resolution,
                boxes=box_corners(sample, meta['lidar2ego']),
                title=f'predicted points from above, {title}')
            gt = getattr(sample, 'gt_depth', None)
            if gt is not None:
                errs = [
                    lidar_abs_rel(depth[i], gt[i], meta['img_aug_matrix'][i],
                                  self.eval_range) for i in range(len(cams))
                ]
                files['error.png'] = error_mosaic(
                    images, [e['uv'] for e in errs],
                    [e['abs_rel'] for e in errs],
                    cams,
                    max_error=self.max_error,
                    title=f'Abs Rel at the LiDAR points, median-scaled\n'
                    f'{title}')
            for fname, img in files.items():
                write_rgb(osp.join(tmp, fname), img)
            np.savez_compressed(
                osp.join(tmp, 'depth.npz'), **{
                    cam: depth_np[i]
                    for i, cam in enumerate(cams)
                })
            written = sorted(list(files) + ['points.ply', 'depth.npz'])
            replace_dir(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return dict(files=[osp.join(final, f) for f in written], mosaic=mosaic)
