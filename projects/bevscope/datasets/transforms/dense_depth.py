"""Dense true depth of the synthetic world at the network input resolution."""
import os.path as osp
from typing import Optional

import cv2
import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS
from mmengine.fileio import get

from ...synthetic import DEPTH_SCALE, dense_depth_path


@TRANSFORMS.register_module()
class LoadSurroundDenseDepth(BaseTransform):
    """Load the dense true depth of every camera's target frame.

    For evaluation against dense ground truth on the synthetic world
    (``SurroundDepthMetric(gt='dense')``): its generator writes
    ``depth_dense/<CAM>/<stem>.png`` (uint16, metres * ``DEPTH_SCALE``, 0 =
    sky) beside each image. The depth is brought to the network input
    resolution with the sample's ``img_aug_matrix``: input pixel (u', v')
    takes the original-resolution depth at the pixel nearest to
    ``inv(img_aug_matrix) @ (u', v', 1)`` (nearest, so that a foreground and
    a background depth are never blended at an edge), and 0 (no GT) where
    that falls outside the image. Place it after the resize / crop.

    It works on either side of ``PackSurroundInputs``: on the unpacked
    results it adds the key below; on packed ones (``data_samples``
    present) it sets the data sample's field of the same name, reading the
    keys from its metainfo.

    Required Keys: img_path (the N target image paths), img_aug_matrix (N,
    3, 3), img_shape (H, W), ori_shape (H0, W0), cam_names, token

    Added Keys: gt_dense_depth (np.ndarray): (N, H, W) float32 metres, 0
    where there is no ground truth

    Args:
        data_root (str, optional): Root of the synthetic dataset. Defaults
            to None: derived from each image path
            (``<root>/samples/<CAM>/<file>`` or ``sweeps/...``).
        backend_args (dict, optional): mmengine file backend arguments.
            Defaults to None.
    """

    def __init__(self,
                 data_root: Optional[str] = None,
                 backend_args: Optional[dict] = None) -> None:
        self.data_root = data_root
        self.backend_args = backend_args

    def _read(self, img_path: str, ori_shape: tuple, where: str) -> np.ndarray:
        """Original-resolution depth of one image, (H0, W0) float32 m."""
        root = self.data_root or osp.dirname(
            osp.dirname(osp.dirname(img_path)))
        path = dense_depth_path(root, img_path)
        try:
            buf = get(path, backend_args=self.backend_args)
        except FileNotFoundError as err:
            raise FileNotFoundError(
                f'dense depth {path} not found ({where}); dense GT exists '
                'for the synthetic world only') from err
        raw = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
            raise ValueError(f'dense depth {path} ({where}) is not a '
                             'single-channel uint16 PNG')
        if raw.shape != tuple(ori_shape):
            raise ValueError(f'dense depth {path} ({where}) is {raw.shape}, '
                             f'the image {tuple(ori_shape)}')
        return raw.astype(np.float32) / np.float32(DEPTH_SCALE)

    def _load(self, info: dict) -> np.ndarray:
        """(N, H, W) dense depth at input resolution from the keys."""
        height, width = info['img_shape'][:2]
        aug = np.asarray(info['img_aug_matrix'], dtype=np.float64)
        v, u = np.mgrid[0:height, 0:width]
        pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        out = np.zeros((len(info['cam_names']), height, width), np.float32)
        for i, (cam,
                path) in enumerate(zip(info['cam_names'], info['img_path'])):
            depth = self._read(path, info['ori_shape'][:2],
                               f'sample {info["token"]}, camera {cam}')
            src = np.linalg.inv(aug[i]) @ pix
            su = np.rint(src[0] / src[2]).astype(np.int64)
            sv = np.rint(src[1] / src[2]).astype(np.int64)
            ok = (su >= 0) & (su < depth.shape[1]) & (sv >= 0) & (
                sv < depth.shape[0])
            flat = out[i].reshape(-1)
            flat[ok] = depth[sv[ok], su[ok]]
        return out

    def transform(self, results: dict) -> dict:
        """Load the dense depth; see the class docstring for the keys."""
        sample = results.get('data_samples')
        if sample is None:
            results['gt_dense_depth'] = self._load(results)
        else:
            sample.set_field(self._load(sample.metainfo), 'gt_dense_depth')
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(data_root={self.data_root}, '
                f'backend_args={self.backend_args})')
