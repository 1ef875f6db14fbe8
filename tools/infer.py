"""Depth pictures, point clouds and videos from a BEVScope checkpoint.

    python tools/infer.py CONFIG CKPT --out DIR [--data-root D] [--split val]
        [--sample-token T [T ...] | --scene NAME | --num-samples K]
    python tools/infer.py CONFIG CKPT --out DIR --images DIR [--calib FILE]

Per sample it writes ``DIR/<keyframe index>_<sample token>/``:
``depth_<CAM>.png`` (inverse depth in a perceptual colour map over a fixed
range, colour bar in metres; at the original image size or the network
input's, ``--depth-size``), ``mosaic.png`` (the cameras in the nuScenes
layout above their depth maps, titled with the scene, keyframe, sample and
checkpoint),
``points.ply`` (the fused point cloud of all cameras in the ego frame of
the keyframe, coloured by the images, points outside the evaluation range
dropped; camera by camera in the config's order, each row-major),
``bev.png`` (that cloud from above with the ego vehicle, the annotated
boxes, labelled range rings and a legend), ``error.png`` (Abs Rel per LiDAR
point over the images, where the split has depth ground truth) and
``depth.npz`` (the depth maps in metres at the network input resolution,
one array per camera). ``--scene`` also writes ``DIR/<scene>.mp4`` (or
``.gif``) of the mosaics in time order. Every sample folder and video is
written under a temporary name and renamed when complete.

The depth comes from ``projects.bevscope.apis.SurroundDepthInferencer``
(depth from Python without the pictures), the pictures from
``projects.bevscope.visualization.SampleWriter`` and ``Video``.
"""
import argparse
import os
import os.path as osp
import sys
import warnings
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch
from mmengine.config import DictAction
from mmengine.logging import MMLogger
from mmengine.utils import ProgressBar

ROOT = osp.dirname(osp.dirname(osp.abspath(__file__)))
if ROOT not in sys.path:  # so that custom_imports finds projects.bevscope
    sys.path.insert(0, ROOT)

from projects.bevscope.utils import ConfigError, InferError  # noqa: E402


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description='Depth pictures, point clouds and videos of a BEVScope '
        'checkpoint')
    parser.add_argument('config', help='config file')
    parser.add_argument('checkpoint', help='checkpoint file')
    parser.add_argument('--out', required=True, help='output folder')
    parser.add_argument(
        '--data-root', help='dataset root (default: the config\'s)')
    parser.add_argument(
        '--split',
        default='val',
        help='info file bevscope_infos_<split>.pkl (default: val)')
    pick = parser.add_mutually_exclusive_group()
    pick.add_argument('--sample-token', nargs='+', help='the samples to show')
    pick.add_argument(
        '--scene', help='every sample of a scene (name or token), and a video')
    pick.add_argument(
        '--num-samples',
        type=int,
        help='this many samples evenly spaced over the split (default: all)')
    pick.add_argument(
        '--images',
        help='a folder of one sub-folder per camera (named as in the '
        'config), frame k = the k-th image of each by name')
    parser.add_argument(
        '--calib',
        help='with --images: calibration JSON, camera name -> nuScenes '
        'calibrated_sensor record (translation, rotation as w x y z, '
        'camera_intrinsic); default: <images>/calibration.json')
    parser.add_argument('--batch-size', type=int, default=4)
    parser.add_argument('--num-workers', type=int, default=2)
    parser.add_argument(
        '--device',
        default='cuda' if torch.cuda.is_available() else 'cpu',
        help='torch device (default: cuda if available, else cpu)')
    parser.add_argument(
        '--depth-range',
        type=float,
        nargs=2,
        default=(5.0, 80.0),
        metavar=('NEAR', 'FAR'),
        help='metres at the two ends of the depth colour map (5 80)')
    parser.add_argument(
        '--cmap', default='magma', help='matplotlib colour map (magma)')
    parser.add_argument(
        '--depth-size',
        choices=['original', 'input'],
        default='original',
        help='size of the per-camera depth PNGs: the original image '
        '(the prediction upsampled as the metric reads it) or the network '
        'input (original)')
    parser.add_argument(
        '--bev-range',
        type=float,
        default=40.0,
        help='half side of the BEV picture, metres (40)')
    parser.add_argument(
        '--bev-resolution',
        type=float,
        default=10.0,
        help='BEV pixels per metre (10)')
    parser.add_argument(
        '--max-error',
        type=float,
        default=0.5,
        help='Abs Rel at the top of the error colour map (0.5)')
    parser.add_argument(
        '--video',
        choices=['mp4', 'gif'],
        default='mp4',
        help='video format for --scene (mp4; gif if OpenCV cannot write '
        'mp4)')
    parser.add_argument(
        '--fps',
        type=float,
        default=2.0,
        help='video frame rate (2 = the keyframe rate)')
    parser.add_argument(
        '--cfg-options',
        nargs='+',
        action=DictAction,
        help='override config entries, xxx=yyy; a key must exist or be '
        'an argument of what its entry builds')
    args = parser.parse_args(argv)
    if args.calib and not args.images:
        parser.error('--calib needs --images')
    if args.num_samples is not None and args.num_samples < 1:
        parser.error('--num-samples must be >= 1')
    if args.batch_size < 1:
        parser.error('--batch-size must be >= 1')
    return args


def run(inferencer, items: Dict, out: str,
        args: argparse.Namespace) -> List[str]:
    """Predict the items batch by batch and write every output.

    Args:
        inferencer (SurroundDepthInferencer): The model.
        items (dict): From ``split_inputs`` or ``folder_inputs``.
        out (str): Output folder (created).
        args (argparse.Namespace): The options.

    Returns:
        list[str]: The files written.
    """
    from projects.bevscope.visualization import SampleWriter, Video
    os.makedirs(out, exist_ok=True)
    writer = SampleWriter(
        out,
        inferencer.eval_range,
        depth_range=args.depth_range,
        cmap=args.cmap,
        depth_size=args.depth_size,
        bev_range=args.bev_range,
        bev_resolution=args.bev_resolution,
        max_error=args.max_error)
    video = None
    if items['scene'] is not None:
        video = Video(osp.join(out, items['scene']), args.video, args.fps)
    written, k = [], 0
    bar = ProgressBar(len(items['names']), file=sys.stderr)
    try:
        for batch in inferencer.preprocess(
                items['dataset'],
                batch_size=args.batch_size,
                num_workers=args.num_workers):
            for j, sample in enumerate(inferencer.forward(batch)):
                imgs = batch['inputs']['imgs'][j][:, 0]
                imgs = imgs.permute(0, 2, 3, 1).numpy().astype(np.uint8)
                result = writer(sample, imgs, items['names'][k],
                                items['titles'][k])
                written += result['files']
                if video is not None:
                    video.add(result['mosaic'])
                k += 1
                bar.update()
        if video is not None:
            written.append(video.close())
    except BaseException:
        if video is not None:
            video.discard()
        raise
    sys.stderr.write('\n')
    return written


def main(argv: Optional[Sequence[str]] = None) -> List[str]:
    args = parse_args(argv)
    # setuptools' notice on mmengine's pkg_resources import is no news to a
    # user of this tool, and would bury a one-line error
    warnings.filterwarnings(
        'ignore', message='pkg_resources is deprecated', category=UserWarning)
    # the dataset's and checkpoint loader's INFO lines would bury the output
    if MMLogger.check_instance_created('bevscope_infer'):
        MMLogger.get_instance('bevscope_infer')  # make it the current one
    else:
        MMLogger.get_instance('bevscope_infer', log_level='WARNING')
    try:
        from projects.bevscope.apis import (SurroundDepthInferencer,
                                            checkpoint_name, folder_inputs,
                                            init_scope, split_inputs)
        from projects.bevscope.utils import load_config
        from projects.bevscope.visualization.depth_vis import colour_table
        cfg = load_config(args.config, args.cfg_options)
        init_scope(cfg)
        colour_table(args.cmap)
        if not 0 < args.depth_range[0] < args.depth_range[1]:
            raise InferError(f'--depth-range must be 0 < NEAR < FAR, got '
                             f'{args.depth_range}')
        ckpt = checkpoint_name(args.checkpoint)
        if args.images:
            items = folder_inputs(cfg, args.images, args.calib, ckpt)
        else:
            items = split_inputs(cfg, args.split, args.data_root,
                                 args.sample_token, args.scene,
                                 args.num_samples, ckpt)
        inferencer = SurroundDepthInferencer(cfg, args.checkpoint, args.device)
    except (InferError, ConfigError, ValueError) as err:
        sys.exit(f'error: {err}')
    written = run(inferencer, items, args.out, args)
    for path in written:
        print(path)
    return written


if __name__ == '__main__':
    main()
