"""Bad data is named, never silently used, never leaves half an output.

Every case breaks a copy of the generated test world (``synthetic_root`` /
``synthetic_infos``) in ``tmp_path``; the session's world stays intact.
"""
import copy
import itertools
import logging
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import mmcv
import mmengine
import pytest
import torch
from mmdet3d.registry import DATASETS
from mmengine.dataset import pseudo_collate
from mmengine.logging import MMLogger
from mmengine.registry import init_default_scope

import projects.bevscope  # noqa: F401 (registers the modules)
from projects.bevscope.datasets.converters import (create_surround_infos,
                                                   nuscenes_converter)
from projects.bevscope.utils import (BadImageError, ConversionError, DataError,
                                     image_defect)
import tiny

ROOT = Path(__file__).resolve().parents[2]
VERSION = 'v1.0-mini'
SIZE = (48, 80)


@pytest.fixture(autouse=True, scope='module')
def scope():
    init_default_scope('mmdet3d')


# ---------------------------------------------------------------------------
# images
# ---------------------------------------------------------------------------
def train_dataset(infos: dict, ann_file: str, **kwargs):
    return DATASETS.build(
        dict(
            type='SurroundDepthDataset',
            data_root=infos['data_root'],
            ann_file=ann_file,
            pipeline=[
                dict(type='LoadSurroundFrames'),
                dict(type='SurroundResizeCrop', size=SIZE),
                dict(type='PackSurroundInputs')
            ],
            **kwargs))


def with_broken_image(infos: dict, tmp_path: Path, make_bad) -> tuple:
    """An info file whose first sample reads a broken copy of one image.

    Args:
        make_bad: bytes of the original JPEG -> (suffix, broken bytes).

    Returns:
        tuple: (info file, broken image path, token, camera).
    """
    data = copy.deepcopy(mmengine.load(infos['train']))
    info = data['data_list'][0]
    cam = data['metainfo']['cam_names'][1]
    frame = info['images'][cam]
    original = Path(infos['data_root'], frame['img_path'])
    suffix, broken = make_bad(original.read_bytes())
    bad = tmp_path / f'broken{suffix}'
    bad.write_bytes(broken)
    frame['img_path'] = str(bad)
    ann_file = tmp_path / 'infos_train.pkl'
    mmengine.dump(data, str(ann_file))
    return str(ann_file), str(bad), info['token'], cam


def as_png(jpeg: bytes) -> bytes:
    """The same picture (same size) encoded as PNG."""
    ok, png = cv2.imencode('.png', mmcv.imfrombytes(jpeg))
    assert ok
    return png.tobytes()


def truncated_png(jpeg: bytes) -> bytes:
    png = as_png(jpeg)
    return png[:len(png) * 2 // 3]


def corrupt_png(jpeg: bytes) -> bytes:
    png = bytearray(as_png(jpeg))
    png[len(png) // 2] ^= 0x5A  # inside IDAT: its CRC no longer matches
    return bytes(png)


def with_exif_thumbnail(jpeg: bytes, thumb: bytes) -> bytes:
    """``jpeg`` with an EXIF segment (APP1, as cameras write it) whose
    thumbnail is the whole JPEG ``thumb``, its own ``FF D8 ... FF D9``.

    The TIFF structure: IFD0 without entries, IFD1 with the thumbnail's
    offset (JPEGInterchangeFormat) and length, then the thumbnail.
    """

    def entry(tag, value):  # one LONG
        return struct.pack('>HHII', tag, 4, 1, value)

    ifd1 = struct.pack('>H', 2) + entry(0x0201, 44) + entry(
        0x0202, len(thumb)) + struct.pack('>I', 0)
    tiff = b'MM\x00\x2a' + struct.pack('>IHI', 8, 0, 14) + ifd1 + thumb
    payload = b'Exif\x00\x00' + tiff
    app1 = b'\xff\xe1' + struct.pack('>H', len(payload) + 2) + payload
    return jpeg[:2] + app1 + jpeg[2:]


def cut_after_thumbnail(jpeg: bytes) -> bytes:
    """``jpeg`` with a thumbnail, cut right after the thumbnail's end."""
    thumb = cv2.imencode('.jpg', mmcv.imfrombytes(jpeg)[:8, :8])[1].tobytes()
    full = with_exif_thumbnail(jpeg, thumb)
    return full[:full.index(thumb) + len(thumb)]


def test_truncated_jpeg_after_an_exif_thumbnail_is_found(synthetic_infos):
    """The thumbnail's own end-of-image marker is not the file's end."""
    info = mmengine.load(synthetic_infos['train'])['data_list'][0]
    img = next(iter(info['images'].values()))
    jpeg = Path(synthetic_infos['data_root'], img['img_path']).read_bytes()
    thumb = cv2.imencode('.jpg', mmcv.imfrombytes(jpeg)[:8, :8])[1].tobytes()
    full = with_exif_thumbnail(jpeg, thumb)
    assert thumb.startswith(b'\xff\xd8') and thumb.endswith(b'\xff\xd9')
    decoded = mmcv.imfrombytes(full)  # the decoder reads the file
    assert decoded.shape[:2] == (img['height'], img['width'])
    assert image_defect(full) is None
    cut = cut_after_thumbnail(jpeg)
    assert cut.endswith(b'\xff\xd9')  # what a look at the end sees
    # the thumbnail ends the EXIF segment: the cut is before the next one
    assert image_defect(cut) == (
        f'a truncated JPEG (cut at byte {len(cut)}, before its image data)')
    assert image_defect(cut[:-3]) == (
        f'a truncated JPEG (segment FF E1 at byte 2 needs {len(cut)} bytes, '
        f'the file has {len(cut) - 3})')
    for end in (len(full) - 100, len(full) * 2 // 3, len(cut) + 10, 5):
        assert 'truncated JPEG' in image_defect(full[:end]), end


def test_truncated_jpeg_decodes_silently_without_the_check(synthetic_infos):
    """Why the check exists: OpenCV returns a full-size image for it."""
    info = mmengine.load(synthetic_infos['train'])['data_list'][0]
    img = next(iter(info['images'].values()))
    jpeg = Path(synthetic_infos['data_root'], img['img_path']).read_bytes()
    cut = jpeg[:int(len(jpeg) * 0.56)]
    decoded = mmcv.imfrombytes(cut)
    assert decoded is not None
    assert decoded.shape[:2] == (img['height'], img['width'])
    assert image_defect(jpeg) is None
    assert 'truncated JPEG' in image_defect(cut)
    assert image_defect(jpeg + b'\0\0') is None  # zero padding is fine
    assert image_defect(as_png(jpeg)) is None
    assert 'truncated PNG' in image_defect(truncated_png(jpeg))
    assert 'fails its CRC check' in image_defect(corrupt_png(jpeg))


@pytest.mark.parametrize(
    'make_bad, says', [
        (lambda b: ('.jpg', b[:int(len(b) * 0.56)]),
         'is a truncated JPEG (no end-of-image marker FF D9)'),
        (lambda b: ('.png', corrupt_png(b)), 'is a corrupt PNG (chunk IDAT '),
        (lambda b: ('.png', truncated_png(b)), 'is a truncated PNG (chunk '),
        (lambda b: ('.jpg', b''), 'is empty (0 bytes)'),
        (lambda b: ('.jpg', cut_after_thumbnail(b)),
         'is a truncated JPEG (cut at byte '),
    ],
    ids=[
        'truncated-jpeg', 'crc-png', 'truncated-png', 'zero-byte',
        'cut-after-thumbnail'
    ])
def test_bad_image_fails_naming_the_file(synthetic_infos, tmp_path, make_bad,
                                         says):
    ann_file, bad, token, cam = with_broken_image(synthetic_infos, tmp_path,
                                                  make_bad)
    dataset = train_dataset(synthetic_infos, ann_file)
    assert dataset.on_bad_image == 'fail'
    with pytest.raises(BadImageError) as err:
        dataset.prepare_data(0)
    assert str(err.value).startswith(
        f'image {bad} (sample token {token}, camera {cam}, frame id 0) '
        f'{says}')
    assert '\n' not in str(err.value)


def test_garbage_file_names_the_file_not_a_cv2_error(synthetic_infos,
                                                     tmp_path):
    ann_file, bad, token, cam = with_broken_image(
        synthetic_infos, tmp_path, lambda b: ('.jpg', b'<html>404</html>\n'))
    dataset = train_dataset(synthetic_infos, ann_file)
    with pytest.raises(BadImageError) as err:
        dataset.prepare_data(0)
    assert str(err.value) == (
        f'cannot decode image {bad} (sample token {token}, camera {cam}, '
        f'frame id 0): not an image file the cv2 backend reads')


class Records(logging.Handler):

    def __init__(self):
        super().__init__(logging.WARNING)
        self.lines = []

    def emit(self, record):
        self.lines.append(record.getMessage())


def test_skip_warns_once_per_file_and_draws_another(synthetic_infos, tmp_path):
    ann_file, bad, token, cam = with_broken_image(
        synthetic_infos, tmp_path, lambda b: ('.jpg', b[:len(b) // 2]))
    dataset = train_dataset(synthetic_infos, ann_file, on_bad_image='skip')
    assert len(dataset) > 1
    dataset._rand_another = lambda: 1  # a bad sample 0 is replaced by 1
    logger = MMLogger.get_current_instance()
    records = Records()
    logger.addHandler(records)
    try:
        out = dataset[0]
    finally:
        logger.removeHandler(records)
    assert out['data_samples'].metainfo['token'] == dataset.get_data_info(
        1)['token']
    skipped = [line for line in records.lines if 'sample skipped' in line]
    assert skipped == [
        f'image {bad} (sample token {token}, camera {cam}, frame id 0) is a '
        f'truncated JPEG (no end-of-image marker FF D9); sample skipped '
        f'(on_bad_image="skip")'
    ]
    assert dataset.bad_image_counter.total() == 1
    # other errors are not skipped: a missing file still fails
    data = mmengine.load(ann_file)
    img = data['data_list'][0]['images'][data['metainfo']['cam_names'][1]]
    img['img_path'] = str(tmp_path / 'missing.jpg')
    mmengine.dump(data, ann_file)
    dataset = train_dataset(synthetic_infos, ann_file, on_bad_image='skip')
    with pytest.raises(FileNotFoundError, match='missing.jpg'):
        dataset[0]


def test_skip_count_reaches_the_main_process(synthetic_infos, tmp_path):
    """DataLoader workers hold copies of the dataset: the count is shared."""
    ann_file, _, _, _ = with_broken_image(synthetic_infos, tmp_path, lambda b:
                                          ('.jpg', b''))
    dataset = train_dataset(synthetic_infos, ann_file, on_bad_image='skip')
    dataset._rand_another = lambda: 1  # a bad sample 0 is replaced by 1
    order = [0, 1, 0, 1, 0]
    loader = torch.utils.data.DataLoader(
        dataset,
        batch_size=1,
        sampler=order,
        num_workers=2,
        collate_fn=pseudo_collate)
    tokens = [b['data_samples'][0].metainfo['token'] for b in loader]
    good = dataset.get_data_info(1)['token']
    assert tokens == [good] * len(order)
    assert dataset.bad_image_counter.pop() == order.count(0)
    assert dataset.bad_image_counter.total() == 0


def all_bad(infos: dict, tmp_path: Path) -> tuple:
    """An info file whose every sample reads a truncated copy of one image.

    Returns:
        tuple: (info file, the broken image paths in sample order).
    """
    data = copy.deepcopy(mmengine.load(infos['train']))
    cam = data['metainfo']['cam_names'][1]
    paths = []
    for k, info in enumerate(data['data_list']):
        frame = info['images'][cam]
        jpeg = Path(infos['data_root'], frame['img_path']).read_bytes()
        paths.append(tmp_path / f'broken{k}.jpg')
        paths[-1].write_bytes(jpeg[:len(jpeg) // 2])
        frame['img_path'] = str(paths[-1])
    ann_file = tmp_path / 'infos_train.pkl'
    mmengine.dump(data, str(ann_file))
    return str(ann_file), [str(p) for p in paths]


def test_a_split_of_bad_images_is_one_error_line(synthetic_infos, tmp_path):
    """Not mmengine's "Cannot find valid image" after 1001 warnings."""
    ann_file, paths = all_bad(synthetic_infos, tmp_path)
    count = len(paths)
    dataset = train_dataset(
        synthetic_infos, ann_file, on_bad_image='skip', max_refetch=count + 2)
    order = itertools.cycle(list(range(1, count)) + [0])
    dataset._rand_another = lambda: next(order)  # every sample, in turn
    logger = MMLogger.get_current_instance()
    records = Records()
    logger.addHandler(records)
    try:
        with pytest.raises(DataError) as err:
            dataset[0]
    finally:
        logger.removeHandler(records)
    token = dataset.get_data_info(0)['token']
    cam = dataset.cam_names[1]
    assert str(err.value) == (
        f'no usable sample in {ann_file}: {count + 3} draws in a row met a '
        f'bad image (on_bad_image="skip"), {count} bad image file(s) in '
        f'all, the first: image {paths[0]} (sample token {token}, camera '
        f'{cam}, frame id 0) is a truncated JPEG (no end-of-image marker FF '
        f'D9)')
    # one warning per file, not one per draw
    skipped = [line for line in records.lines if 'sample skipped' in line]
    assert len(skipped) == count
    assert [line.split()[1] for line in skipped] == paths
    assert dataset.bad_image_counter.total() == count + 3


def test_training_on_a_split_of_bad_images_prints_one_line(
        synthetic_infos, tmp_path):
    """tools/train.py, the error raised in a DataLoader worker."""
    ann_file, paths = all_bad(synthetic_infos, tmp_path)
    config = tmp_path / 'bad_split.py'
    base = ROOT / 'configs' / 'bevscope_bevformer_synthetic.py'
    data = dict(data_root=synthetic_infos['data_root'])
    config.write_text(
        f'_base_ = [{str(base)!r}]\n'
        f'train_dataloader = dict(num_workers=1, persistent_workers=False,\n'
        f'    dataset=dict(ann_file={ann_file!r}, on_bad_image="skip",\n'
        f'                 max_refetch=5, **{data}))\n'
        f'val_dataloader = dict(num_workers=0, persistent_workers=False,\n'
        f'    dataset=dict(ann_file={synthetic_infos["val"]!r}, **{data}))\n'
        'test_dataloader = val_dataloader\n')
    with pytest.raises(SystemExit) as err:
        tiny.load_tool('train.py').main(
            [str(config), '--work-dir',
             str(tmp_path / 'work')])
    message = err.value.code
    assert message.startswith(
        f'error: no usable sample in {ann_file}: 6 draws in a row met a bad '
        f'image (on_bad_image="skip"), ')
    assert ' bad image file(s) in all, the first: image ' in message
    assert message.endswith(' is a truncated JPEG (no end-of-image marker FF '
                            'D9)')
    assert '\n' not in message


def test_bad_image_option_is_checked(synthetic_infos):
    with pytest.raises(ValueError, match='on_bad_image'):
        train_dataset(
            synthetic_infos, synthetic_infos['train'], on_bad_image='ignore')
    with pytest.raises(ValueError, match='test_mode'):
        train_dataset(
            synthetic_infos,
            synthetic_infos['val'],
            on_bad_image='skip',
            test_mode=True)


# ---------------------------------------------------------------------------
# the converter
# ---------------------------------------------------------------------------
def copy_world(src: str, dst: Path) -> Path:
    """The tables copied, every data file a symlink (break by replacing)."""
    shutil.copytree(Path(src, VERSION), dst / VERSION)
    for folder in ('samples', 'sweeps', 'maps'):
        for path in Path(src, folder).rglob('*'):
            if path.is_file():
                target = dst / path.relative_to(src)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.symlink(path, target)
    return dst


def replace(path: Path, data: bytes) -> None:
    """Replace a (symlinked) file without touching the original."""
    path.unlink()
    path.write_bytes(data)


def snapshot(folder: Path) -> dict:
    """Relative path -> bytes of every file under ``folder`` (hidden too)."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob('*')) if p.is_file()
    }


@pytest.fixture
def world(synthetic_root, tmp_path):
    return copy_world(synthetic_root, tmp_path / 'world')


@pytest.fixture
def old_outputs(synthetic_infos, tmp_path):
    """An output folder with the files of an earlier conversion, each
    holding its own name (a rewrite would show even if identical)."""
    out = tmp_path / 'out'
    shutil.copytree(synthetic_infos['out_dir'], out)
    for path in out.rglob('*'):
        if path.is_file():
            path.write_bytes(b'old ' + str(path.relative_to(out)).encode())
    return out


def val_sample(root: Path) -> tuple:
    """The tables and the second keyframe of the world's val scene."""
    nusc = nuscenes_converter.load_tables(str(root), VERSION)
    token = nuscenes_converter.split_samples(nusc, 'mini_val')[1]
    return nusc, nusc.get('sample', token)


def check_fails(root: Path, out: Path, message: str, whole=True) -> None:
    """The conversion fails with ``message`` (or a message starting so)
    and writes nothing: no new folder, or the old outputs untouched."""
    before = snapshot(out) if out.exists() else None
    with pytest.raises(ConversionError) as err:
        create_surround_infos(str(root), str(out), VERSION)
    if whole:
        assert str(err.value) == message
    else:
        assert str(err.value).startswith(message)
    assert '\n' not in str(err.value)
    if before is None:
        assert not out.exists()
    else:
        assert snapshot(out) == before


def test_missing_root_empty_folder_wrong_version(tmp_path):
    out = tmp_path / 'out'
    check_fails(tmp_path / 'nowhere', out,
                f'dataset root {tmp_path / "nowhere"} not found')
    (tmp_path / 'empty').mkdir()
    check_fails(
        tmp_path / 'empty', out, f'nuScenes {VERSION} tables '
        f'{tmp_path / "empty" / VERSION} not found in {tmp_path / "empty"} '
        f'(is it a nuScenes dataset root?)')


def test_wrong_version_names_the_one_found(world, tmp_path):
    with pytest.raises(ConversionError) as err:
        create_surround_infos(
            str(world), str(tmp_path / 'out'), 'v1.0-trainval')
    assert str(err.value) == (
        f'nuScenes v1.0-trainval tables {world / "v1.0-trainval"} not found '
        f'in {world}; it has {VERSION} (pick it with --version)')
    assert not (tmp_path / 'out').exists()


def test_truncated_table_is_named(world, old_outputs):
    table = world / VERSION / 'sample_data.json'
    text = table.read_bytes()
    table.write_bytes(text[:len(text) // 2])
    check_fails(
        world,
        old_outputs,
        f'table {table} is not valid JSON (truncated?): ',
        whole=False)


def test_truncated_pcd_is_named(world, old_outputs):
    nusc, sample = val_sample(world)
    lidar = Path(nusc.get_sample_data_path(sample['data']['LIDAR_TOP']))
    points = lidar.read_bytes()
    cut = len(points) * 2 // 3 + 3  # not a whole number of points
    replace(lidar, points[:cut])
    check_fails(
        world, old_outputs,
        f'LiDAR keyframe {lidar} of sample {sample["token"]} is truncated: '
        f'{cut} bytes is not a whole number of 20-byte points (x, y, z, '
        f'intensity, ring as float32)')


def test_missing_lidar_keyframe_file_and_record(world, old_outputs):
    nusc, sample = val_sample(world)
    lidar = Path(nusc.get_sample_data_path(sample['data']['LIDAR_TOP']))
    lidar.unlink()
    check_fails(
        world, old_outputs,
        f'LiDAR keyframe {lidar} of sample {sample["token"]} not found')
    # the sample_data record itself gone
    table = world / VERSION / 'sample_data.json'
    records = mmengine.load(str(table))
    lidar_token = sample['data']['LIDAR_TOP']
    mmengine.dump([r for r in records if r['token'] != lidar_token],
                  str(table))
    check_fails(
        world, old_outputs, f'sample {sample["token"]} has no LIDAR_TOP '
        f'keyframe in {table}')


def test_missing_sweep_image_is_found_by_the_converter(world, old_outputs):
    nusc, sample = val_sample(world)
    sd = nusc.get('sample_data', sample['data']['CAM_BACK'])
    sweep = Path(nusc.get_sample_data_path(sd['next']))
    assert '/sweeps/' in str(sweep)
    sweep.unlink()
    check_fails(
        world, old_outputs, f'camera image {sweep} not found (sample '
        f'{sample["token"]}, camera CAM_BACK, next frame)')


def test_failure_in_val_leaves_the_old_outputs(world, old_outputs,
                                               monkeypatch):
    """All or nothing: train is converted, val fails, nothing changes."""
    before = snapshot(old_outputs)
    calls = []

    def failing_export(self, info, *args):
        calls.append(info['token'])
        if len(calls) == 2:
            raise ConversionError('export failed')
        return original(self, info, *args)

    original = nuscenes_converter.SampleConverter.export_depth
    monkeypatch.setattr(nuscenes_converter.SampleConverter, 'export_depth',
                        failing_export)
    with pytest.raises(ConversionError, match='export failed'):
        create_surround_infos(
            str(world), str(old_outputs), VERSION, overwrite_depth=True)
    assert len(calls) == 2  # train was done, the first val sample written
    assert snapshot(old_outputs) == before


def test_stale_temporary_folder_is_removed(world, tmp_path, capsys):
    out = tmp_path / 'out'
    out.mkdir()
    gone = subprocess.Popen([sys.executable, '-c', 'pass'])
    gone.wait()
    host = nuscenes_converter.socket.gethostname()
    stale = out / f'.bevscope_infos.tmp-{host}-{gone.pid}'
    (stale / 'sparse_depth').mkdir(parents=True)
    alive = out / f'.bevscope_infos.tmp-{host}-{os.getppid()}'
    alive.mkdir()
    paths = create_surround_infos(str(world), str(out), VERSION)
    assert not stale.exists() and alive.exists()
    assert f'removed {stale}, the temporary folder of a stopped run' in (
        capsys.readouterr().out)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [alive.name, 'sparse_depth'] + [Path(p).name for p in paths.values()])


def test_create_data_prints_one_line(world, old_outputs):
    before = snapshot(old_outputs)
    nusc, sample = val_sample(world)
    lidar = Path(nusc.get_sample_data_path(sample['data']['LIDAR_TOP']))
    replace(lidar, b'')
    result = subprocess.run([
        sys.executable, 'tools/create_data.py', 'nuscenes', '--root-path',
        str(world), '--out-dir',
        str(old_outputs), '--version', VERSION
    ],
                            cwd=ROOT,
                            capture_output=True,
                            text=True,
                            timeout=300)
    assert result.returncode == 1
    assert result.stderr == (
        f'error: LiDAR keyframe {lidar} of sample {sample["token"]} is '
        f'truncated: 0 bytes is not a whole number of 20-byte points (x, y, '
        f'z, intensity, ring as float32)\n')
    assert snapshot(old_outputs) == before
