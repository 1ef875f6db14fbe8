"""The synthetic dataset as the nuScenes devkit sees it, and bad input."""
import filecmp
import json
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from nuscenes.eval.detection.utils import category_to_detection_name
from nuscenes.nuscenes import NuScenes
from nuscenes.utils.data_classes import LidarPointCloud
from nuscenes.utils.geometry_utils import points_in_box
from nuscenes.utils.splits import create_splits_scenes

from projects.bevscope.synthetic import (CAMERA_NAMES, SyntheticConfig,
                                         generate, load_dense_depth,
                                         load_instance_mask,
                                         load_instance_table, writer)
import tiny

ROOT = Path(__file__).resolve().parents[2]
cli = tiny.load_tool('create_synthetic_nuscenes')

TABLES = ('category', 'attribute', 'visibility', 'instance', 'sensor',
          'calibrated_sensor', 'ego_pose', 'log', 'scene', 'sample',
          'sample_data', 'sample_annotation', 'map')
MICRO = SyntheticConfig(
    scenes=1, seconds=1.0, scale=0.05, seed=3, lidar_azimuth_steps=90)


@pytest.fixture(scope='module')
def nusc(synthetic_root):
    return NuScenes(
        version='v1.0-mini', dataroot=synthetic_root, verbose=False)


def test_devkit_loads_every_table_quietly(synthetic_root, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        nusc = NuScenes(
            version='v1.0-mini', dataroot=synthetic_root, verbose=False)
    assert capsys.readouterr().out == ''
    for table in TABLES:
        assert len(getattr(nusc, table)) > 0, table
    splits = create_splits_scenes()
    names = [s['name'] for s in nusc.scene]
    assert names[0] in splits['mini_train']
    assert names[1] in splits['mini_val']
    assert {s['channel']
            for s in nusc.sensor} == set(CAMERA_NAMES) | {'LIDAR_TOP'}


def _chain(nusc, first_token):
    out, token = [], first_token
    while token:
        rec = nusc.get('sample_data', token)
        out.append(rec)
        token = rec['next']
    return out


def test_links_rates_and_keyframes(nusc):
    for scene in nusc.scene:
        samples, token = [], scene['first_sample_token']
        while token:
            samples.append(nusc.get('sample', token))
            token = samples[-1]['next']
        assert len(samples) == scene['nbr_samples']
        assert samples[-1]['token'] == scene['last_sample_token']
        for a, b in zip(samples, samples[1:]):
            assert b['prev'] == a['token']
            assert b['timestamp'] - a['timestamp'] == 500000
        first = samples[0]
        for channel, token in first['data'].items():
            chain = _chain(nusc, token)
            assert chain[0]['prev'] == ''
            for a, b in zip(chain, chain[1:]):
                assert nusc.get('sample_data', b['prev']) == a
            dt = np.diff([r['timestamp'] for r in chain])
            period = 50000 if channel == 'LIDAR_TOP' else 1e6 / 12
            assert np.all(np.abs(dt - period) <= 1), channel
            keys = [r for r in chain if r['is_key_frame']]
            assert [k['sample_token']
                    for k in keys] == [s['token'] for s in samples]
            for k, s in zip(keys, samples):
                assert 0 <= s['timestamp'] - k['timestamp'] < 50000
                assert s['data'][channel] == k['token']
            # A sweep belongs to the next keyframe's sample.
            for r in chain:
                s = nusc.get('sample', r['sample_token'])
                assert 0 <= s['timestamp'] - r['timestamp'] < 500000
            if channel.startswith('CAM'):
                assert chain[0]['fileformat'] == 'jpg'
                assert (chain[0]['width'], chain[0]['height']) == (160, 90)
            assert nusc.get(
                'ego_pose', chain[0]
                ['ego_pose_token'])['timestamp'] == chain[0]['timestamp']


def test_calibration_is_nuscenes_scaled(nusc):
    cs = {
        nusc.get('sensor', c['sensor_token'])['channel']: c
        for c in nusc.calibrated_sensor
    }
    front = np.array(cs['CAM_FRONT']['camera_intrinsic'])
    assert front[0, 0] == pytest.approx(1266.417203046554 * 0.1)
    assert front[1, 2] == pytest.approx(491.50706579294757 * 0.1)
    assert cs['LIDAR_TOP']['translation'] == pytest.approx(
        [0.943713, 0.0, 1.84023])
    assert cs['LIDAR_TOP']['camera_intrinsic'] == []


def test_annotations_and_instances(nusc, synthetic_root):
    table = load_instance_table(synthetic_root)
    by_token = {v['instance_token']: v for v in table.values()}
    assert len(by_token) == len(nusc.instance)
    moving_speeds = []
    for inst in nusc.instance:
        anns, token = [], inst['first_annotation_token']
        while token:
            anns.append(nusc.get('sample_annotation', token))
            token = anns[-1]['next']
        assert len(anns) == inst['nbr_annotations']
        assert anns[-1]['token'] == inst['last_annotation_token']
        assert all(a['instance_token'] == inst['token'] for a in anns)
        info = by_token[inst['token']]
        category = nusc.get('category', inst['category_token'])['name']
        assert category == info['category']
        attrs = {
            nusc.get('attribute', t)['name']
            for a in anns
            for t in a['attribute_tokens']
        }
        assert all(len(a['attribute_tokens']) <= 1 for a in anns)
        if info['detection_class'] in ('traffic_cone', 'barrier'):
            assert not attrs and not info['moving']
        else:
            assert len(attrs) == 1
            attr = attrs.pop()
            assert attr == info['attribute']
            assert attr.endswith(('moving', 'with_rider')) == info['moving']
        for a in anns:
            assert a['visibility_token'] in {'1', '2', '3', '4'}
            w, length, h = a['size']
            assert a['translation'][2] == pytest.approx(h / 2)
            if category.startswith('vehicle.'):
                assert length > w
        if info['moving'] and len(anns) > 1:
            v = nusc.box_velocity(anns[0]['token'])
            moving_speeds.append(np.linalg.norm(v[:2]))
            assert moving_speeds[-1] == pytest.approx(info['speed'], rel=1e-3)
    assert moving_speeds and max(moving_speeds) > 10.0
    pts = [a['num_lidar_pts'] for a in nusc.sample_annotation]
    assert max(pts) > 20


def test_dense_depth_and_masks_cover_every_image(nusc, synthetic_root):
    table = load_instance_table(synthetic_root)
    seen, sky = set(), 0
    for sd in nusc.sample_data:
        if sd['sensor_modality'] != 'camera':
            continue
        depth = load_dense_depth(synthetic_root, sd['filename'])
        mask = load_instance_mask(synthetic_root, sd['filename'])
        assert depth.shape == mask.shape == (sd['height'], sd['width'])
        # The road is below the horizon in every camera; sky only above.
        assert np.all(depth[-1] > 0)
        sky += int(np.sum(depth[:sd['height'] // 2] == 0))
        assert np.all(depth[-sd['height'] // 3:] > 0)
        assert np.all(mask[depth == 0] == 0)
        seen.update(np.unique(mask[mask > 0]).tolist())
    assert seen and seen <= set(table)
    assert sky > 0


def test_same_seed_gives_identical_tables(tmp_path):
    a = generate(str(tmp_path / 'a'), MICRO, progress=False)
    b = generate(str(tmp_path / 'b'), MICRO, workers=2, progress=False)
    for name in TABLES:
        assert filecmp.cmp(
            f'{a}/v1.0-mini/{name}.json',
            f'{b}/v1.0-mini/{name}.json',
            shallow=False), name
    jpgs = sorted(Path(a).glob('samples/CAM_FRONT/*.jpg'))
    assert jpgs and filecmp.cmp(
        jpgs[0], Path(b) / jpgs[0].relative_to(a), shallow=False)
    other = SyntheticConfig(**{**MICRO.__dict__, 'seed': MICRO.seed + 1})
    c = generate(str(tmp_path / 'c'), other, progress=False)
    assert not filecmp.cmp(
        f'{a}/v1.0-mini/sample_annotation.json',
        f'{c}/v1.0-mini/sample_annotation.json',
        shallow=False)


def test_a_second_val_scene_leaves_the_others_as_they_were(tmp_path):
    """``val_scenes=2`` adds scene-0916 to a world and changes nothing of
    the scenes it already had (same tokens, same pixels), so that the
    training set stays the one the smaller world trains on."""
    base = SyntheticConfig(**{**MICRO.__dict__, 'scenes': 2})
    more = SyntheticConfig(**{**MICRO.__dict__, 'scenes': 3, 'val_scenes': 2})
    a = generate(str(tmp_path / 'a'), base, progress=False)
    b = generate(str(tmp_path / 'b'), more, progress=False)
    splits = create_splits_scenes()

    def scenes(root):
        nusc = NuScenes(version='v1.0-mini', dataroot=root, verbose=False)
        out = {}
        for scene in nusc.scene:
            tokens, token = [], scene['first_sample_token']
            while token:
                tokens.append(token)
                token = nusc.get('sample', token)['next']
            out[scene['name']] = tokens
        return nusc, out

    nusc_a, in_a = scenes(a)
    nusc_b, in_b = scenes(b)
    assert list(in_a) == ['scene-0061', 'scene-0103']
    assert list(in_b) == ['scene-0061', 'scene-0103', 'scene-0916']
    assert [n in splits['mini_val'] for n in in_b] == [False, True, True]
    for name, tokens in in_a.items():
        assert in_b[name] == tokens, name
        for token in tokens:
            for cam in CAMERA_NAMES:
                sd = nusc_a.get('sample_data',
                                nusc_a.get('sample', token)['data'][cam])
                assert filecmp.cmp(
                    Path(a) / sd['filename'],
                    Path(b) / sd['filename'],
                    shallow=False), (name, cam)
    assert not set(in_b['scene-0916']) & set(in_b['scene-0103'])
    with pytest.raises(ValueError, match='val_scenes must be in'):
        SyntheticConfig(scenes=5, val_scenes=3).validate()
    with pytest.raises(ValueError, match='val_scenes must be in'):
        SyntheticConfig(scenes=10, val_scenes=1).validate()


def test_existing_dataset_needs_overwrite(tmp_path, capsys):
    out = tmp_path / 'data'
    generate(str(out), MICRO, progress=False)
    stamp = (out / 'v1.0-mini' / 'scene.json').stat().st_mtime_ns
    with pytest.raises(SystemExit) as err:
        cli.main(['--out', str(out), '--scenes', '1', '--seconds', '1'])
    assert err.value.code == 2
    assert 'already holds a dataset' in capsys.readouterr().err
    assert (out / 'v1.0-mini' / 'scene.json').stat().st_mtime_ns == stamp
    generate(str(out), MICRO, overwrite=True, progress=False)
    assert (out / 'v1.0-mini' / 'scene.json').stat().st_mtime_ns != stamp
    assert sorted(os.listdir(tmp_path)) == ['data']
    # A folder the generator did not write is never replaced.
    alien = tmp_path / 'alien'
    alien.mkdir()
    (alien / 'thesis.tex').write_text('precious')
    with pytest.raises(FileExistsError, match='not written by this'):
        generate(str(alien), MICRO, overwrite=True, progress=False)
    assert (alien / 'thesis.tex').read_text() == 'precious'


@pytest.mark.parametrize('args, message', [
    (['--scenes', '0'], 'must be positive'),
    (['--scale', '-0.5'], 'must be positive'),
    (['--scale', '1.5'], 'scale must be in'),
    (['--scenes', '11'], 'scenes must be in'),
    (['--scenes', '4', '--val-scenes', '3'], 'val_scenes must be in'),
    (['--seconds', '0.5'], 'seconds must be in'),
    (['--exposure-range', '1.2', '0.9'], 'exposure_range must be'),
    (['--exposure-range', '0', '1'], 'exposure_range must be'),
    (['--read-noise', '-0.01'], 'read_noise must be in'),
    (['--shot-noise', '0.5'], 'shot_noise must be in'),
    (['--vignetting', '1.0'], 'vignetting must be in'),
    (['--white-balance', '-1'], 'white_balance must be in'),
])
def test_bad_options_are_clear_errors(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as err:
        cli.main(['--out', str(tmp_path / 'x'), *args])
    assert err.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'x').exists()


def test_failed_run_leaves_nothing(tmp_path, monkeypatch):

    def boom(task):
        raise RuntimeError('render failed')

    monkeypatch.setattr(writer, 'render_task', boom)
    with pytest.raises(RuntimeError, match='render failed'):
        generate(str(tmp_path / 'out'), MICRO, progress=False)
    assert os.listdir(tmp_path) == []


def test_marker_describes_encoding(synthetic_root):
    meta = json.loads((Path(synthetic_root) / 'synthetic.json').read_text())
    assert meta['depth_scale'] == writer.DEPTH_SCALE
    assert meta['config']['scenes'] == 2


def test_every_detection_class_in_the_val_split(nusc):
    """Each of the ten classes has val boxes the devkit evaluates."""
    val = set(create_splits_scenes()['mini_val'])
    seen = set()
    for ann in nusc.sample_annotation:
        scene = nusc.get(
            'scene',
            nusc.get('sample', ann['sample_token'])['scene_token'])
        name = category_to_detection_name(ann['category_name'])
        assert name is not None, ann['category_name']
        if scene['name'] in val and ann['num_lidar_pts'] > 0:
            seen.add(name)
    assert len(seen) == 10, seen


def test_lidar_counts_are_the_returns_of_each_object(nusc, synthetic_root):
    """num_lidar_pts = LiDAR returns whose object id is the box's."""
    table = load_instance_table(synthetic_root)
    index = {v['instance_token']: k for k, v in table.items()}
    total = inside_checked = 0
    for sample in nusc.sample:
        lidar = nusc.get('sample_data', sample['data']['LIDAR_TOP'])
        points = LidarPointCloud.from_file(
            os.path.join(synthetic_root, lidar['filename'])).points[:3]
        ids = np.fromfile(
            writer.lidar_instance_path(synthetic_root, lidar['filename']),
            dtype=np.uint16)
        assert ids.shape == (points.shape[1], )
        _, boxes, _ = nusc.get_sample_data(lidar['token'])
        for box in boxes:
            ann = nusc.get('sample_annotation', box.token)
            mine = ids == index[ann['instance_token']]
            assert ann['num_lidar_pts'] == int(mine.sum())
            total += ann['num_lidar_pts']
            if mine.any():
                # Those returns lie on the object, inside its box.
                assert points_in_box(box, points[:, mine], 1.001).all()
                inside_checked += 1
        # A return with an object id belongs to an annotated box, unless
        # the object is beyond the annotation range (60 m from the ego).
        annotated = [
            index[nusc.get('sample_annotation', b.token)['instance_token']]
            for b in boxes
        ]
        other = (ids > 0) & ~np.isin(ids, annotated)
        assert np.all(np.linalg.norm(points[:2, other], axis=0) > 52.0)
    assert total > 1000 and inside_checked > 20


def _generate_in_child(out: Path, kill: bool) -> subprocess.CompletedProcess:
    """Run ``generate`` (MICRO) in a child; ``kill``: it SIGKILLs itself
    in its first render task."""
    code = f"""
import os, signal, sys
sys.path.insert(0, {str(ROOT)!r})
from projects.bevscope.synthetic import SyntheticConfig, generate, writer
if {kill!r}:
    writer.render_task = lambda task: os.kill(os.getpid(), signal.SIGKILL)
generate({str(out)!r}, SyntheticConfig(**{MICRO.__dict__!r}), progress=False)
"""
    return subprocess.run([sys.executable, '-c', code],
                          capture_output=True,
                          text=True,
                          timeout=300)


def test_killed_run_is_cleaned_up_by_the_next(tmp_path, capsys):
    out = tmp_path / 'data'
    child = _generate_in_child(out, kill=True)
    assert child.returncode == -signal.SIGKILL
    stale = [p.name for p in tmp_path.iterdir()]
    assert len(stale) == 1 and stale[0].startswith('.data.tmp-'), stale
    # A folder of the same pattern whose process lives is left alone.
    sleeper = subprocess.Popen(['sleep', '60'])
    try:
        alive = tmp_path / f'.data.tmp-{sleeper.pid}'
        alive.mkdir()
        generate(str(out), MICRO, progress=False)
        said = capsys.readouterr().out
        assert f'removed stale temporary folder {tmp_path / stale[0]}' in \
            said
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            [alive.name, 'data'])
        assert (out / 'v1.0-mini' / 'scene.json').is_file()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_clean_world_and_camera_model(tmp_path, synthetic_root):
    clean_cfg = SyntheticConfig(**{**MICRO.__dict__, 'clean': True})
    clean = Path(generate(str(tmp_path / 'clean'), clean_cfg, progress=False))
    noisy = Path(generate(str(tmp_path / 'noisy'), MICRO, progress=False))
    table = json.loads((clean / writer.CAMERA_TABLE).read_text())
    assert not table['model'] and table['vignetting'] == 0
    assert all(g == [1.0, 1.0, 1.0] for g in table['gains'].values())
    # Same world, same depth; only the pixels differ.
    for a, b in zip(
            sorted((clean / 'v1.0-mini').glob('*.json')),
            sorted((noisy / 'v1.0-mini').glob('*.json'))):
        assert filecmp.cmp(a, b, shallow=False), a.name
    jpg = sorted(clean.glob('samples/CAM_FRONT/*.jpg'))[0]
    img_clean = cv2.imread(str(jpg)).astype(float)
    img_noisy = cv2.imread(str(noisy / jpg.relative_to(clean))).astype(float)
    assert np.abs(img_clean - img_noisy).mean() > 2.0
    # The default world's cameras differ: gains of one instant.
    table = json.loads(
        (Path(synthetic_root) / writer.CAMERA_TABLE).read_text())
    assert table['model'] and table['vignetting'] == MICRO.vignetting
    first = {}
    for name, gains in table['gains'].items():
        cam = name.split('/')[1]
        first.setdefault(cam, gains)
    green = np.array([g[1] for g in first.values()])
    assert len(green) == 6 and green.max() / green.min() > 1.15
    assert green.min() >= 0.8 * 0.97 and green.max() <= 1.25 * 1.03
