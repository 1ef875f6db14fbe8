"""The tiny study configs the study tests share: the synthetic BEVFormer
config at a tiny size on the test world, and a camera-only variant."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# The synthetic config at a tiny size on the fixture's world; the second
# config is camera-only (no BEV encoder).
TINY = """
_base_ = [{base!r}]
data_root = {data_root!r}
resize = dict(type='SurroundResizeCrop', size=(64, 96))
train_pipeline = [
    resize if t['type'] == resize['type'] else t
    for t in _base_.train_pipeline if t['type'] != 'SurroundColorJitter'
]
test_pipeline = [
    resize if t['type'] == resize['type'] else t
    for t in _base_.test_pipeline
]
loader = dict(num_workers=0, persistent_workers=False)
train_dataloader = dict(
    **loader,
    dataset=dict(
        data_root=data_root, ann_file={train!r}, pipeline=train_pipeline))
test_dataloader = dict(
    **loader,
    dataset=dict(
        data_root=data_root, ann_file={val!r}, pipeline=test_pipeline))
model = dict(
    backbone=dict(base_channels=8),
    img_neck=dict(out_channels=16),
    bev_encoder=dict(
        embed_dims=16, bev_h=8, bev_w=8, num_layers=1, num_heads=2,
        num_points_in_pillar=2, num_points_spatial=2, num_points_temporal=2,
        feedforward_channels=32, dropout=0.0),
    depth_head=dict(
        patch_size=4, grid=(2, 3), num_layers=1, head_dims=8,
        dec_channels=(4, 8, 8, 16, 16)),
    pose_net=dict(
        encoder=dict(base_channels=8), encoder_channels=64,
        dec_channels=16))
"""
CAMERA_ONLY = """
_base_ = ['./tiny_bev.py']
model = dict(bev_encoder=None, img_neck=None)
test_dataloader = dict(dataset=dict(frame_ids=[0]))
"""


def write_configs(folder: Path, synthetic_infos: dict, extra: str = ''):
    """Write ``tiny_bev.py`` (with ``extra`` appended) and ``tiny_cam.py``
    (inheriting it) into ``folder``; return their paths."""
    bev, cam = folder / 'tiny_bev.py', folder / 'tiny_cam.py'
    bev.write_text(
        TINY.format(
            base=str(ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'),
            data_root=synthetic_infos['data_root'] + '/',
            train=synthetic_infos['train'],
            val=synthetic_infos['val']) + extra)
    cam.write_text(CAMERA_ONLY)
    return bev, cam
