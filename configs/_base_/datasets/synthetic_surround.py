# The synthetic nuScenes-format world: the nuScenes dataset config with
# another data_root. Make it with
#   python tools/create_synthetic_nuscenes.py --out data/nuscenes-synthetic
#   python tools/create_data.py nuscenes --root-path data/nuscenes-synthetic \
#       --version v1.0-mini
# (configs/bevscope_bevformer_synthetic.py also shrinks the input for a CPU.)
_base_ = ['./nuscenes_surround.py']

data_root = 'data/nuscenes-synthetic/'
train_dataloader = dict(dataset=dict(data_root=data_root))
val_dataloader = dict(dataset=dict(data_root=data_root))
test_dataloader = val_dataloader
