# The synthetic nuScenes-format world: the nuScenes dataset config with
# another data_root and a tiny input. Make it with
#   python tools/create_synthetic_nuscenes.py --out data/nuscenes-synthetic
#   python tools/create_data.py nuscenes --root-path data/nuscenes-synthetic \
#       --version v1.0-mini
_base_ = ['./nuscenes_surround.py']

data_root = 'data/nuscenes-synthetic/'
img_size = (96, 160)

resize = dict(type='SurroundResizeCrop', size=img_size)
train_pipeline = [
    resize if t['type'] == resize['type'] else t for t in _base_.train_pipeline
]
test_pipeline = [
    resize if t['type'] == resize['type'] else t for t in _base_.test_pipeline
]
train_dataloader = dict(
    dataset=dict(data_root=data_root, pipeline=train_pipeline))
val_dataloader = dict(
    dataset=dict(data_root=data_root, pipeline=test_pipeline))
test_dataloader = val_dataloader
