# Issue 22's control: is the scale-aware tail made by the cameras (gain,
# white balance, noise, vignetting, shadows: the default world) or by the
# scene? The same recipe, seeds and initial weights on the same scenes
# drawn with identical noiseless cameras (`--clean`), at the demo budget.
# Make the clean world first:
#   python tools/create_synthetic_nuscenes.py --clean \
#       --out data/nuscenes-synthetic-clean
#   python tools/create_data.py nuscenes --version v1.0-mini \
#       --root-path data/nuscenes-synthetic-clean \
#       --out-dir data/nuscenes-synthetic-clean
#   python tools/study.py configs/studies/scale_clean.py
_base_ = ['./_base_/synthetic.py']

clean = 'data/nuscenes-synthetic-clean/'
title = 'The scale-aware gap with and without camera effects'
runs = [
    dict(
        name='default world',
        config='configs/bevscope_bevformer_synthetic.py'),
    dict(
        name='clean world',
        config='configs/bevscope_bevformer_synthetic.py',
        cfg_options={
            'train_dataloader.dataset.data_root': clean,
            'val_dataloader.dataset.data_root': clean,
            'test_dataloader.dataset.data_root': clean,
        }),
]
claims = [
    dict(
        claim='camera effects make the scale-aware tail',
        better='clean world',
        worse='default world',
        subset='',
        metric='abs_rel',
        protocol='scale_aware'),
    dict(
        claim='camera effects cost median-scaled depth',
        better='clean world',
        worse='default world',
        subset='',
        metric='abs_rel'),
]
