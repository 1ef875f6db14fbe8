"""Shared pytest fixtures.

The repository root goes on ``sys.path`` so that ``projects.bevscope`` imports
as it does for ``tools/*.py`` and for configs' ``custom_imports``.
"""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope='session')
def synthetic_infos(synthetic_root, tmp_path_factory):
    """BEVScope info files of the synthetic dataset, converted once.

    Returns:
        dict: ``data_root`` (the synthetic dataset), ``out_dir`` (where the
        infos and ``sparse_depth/`` are), ``version`` and one absolute info
        path per written split role (``train``, ``val``), for a dataset
        config's ``data_root`` / ``ann_file``.
    """
    from projects.bevscope.datasets.converters import create_surround_infos
    root = Path(synthetic_root)
    versions = [
        v for v in ('v1.0-mini', 'v1.0-trainval', 'v1.0-test')
        if (root / v).is_dir()
    ]
    assert versions, f'no nuScenes version folder in {root}'
    out_dir = tmp_path_factory.mktemp('synthetic_infos')
    paths = create_surround_infos(
        root_path=str(root), out_dir=str(out_dir), version=versions[0])
    return dict(
        data_root=str(root),
        out_dir=str(out_dir),
        version=versions[0],
        **paths)


@pytest.fixture(scope='session')
def synthetic_root(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A tiny synthetic nuScenes-format dataset, generated once per session.

    Two scenes (``scene-0061`` in mini_train, ``scene-0103`` in mini_val) of
    2 s (4 keyframes) at 160x90 with dense depth and instance masks; see
    ``projects.bevscope.synthetic``. Returns the dataroot (str).
    """
    from projects.bevscope.synthetic import SyntheticConfig, generate
    out = tmp_path_factory.mktemp('synthetic') / 'nuscenes'
    cfg = SyntheticConfig(
        scenes=2, seconds=2.0, scale=0.1, seed=0, lidar_azimuth_steps=540)
    return generate(str(out), cfg, workers=2, progress=False)


@pytest.fixture(scope='session')
def tiny_study(synthetic_infos, tmp_path_factory):
    """The tiny study of ``tests/study_configs.py`` (2 configs x 2 seeds x 2
    steps, curves), trained once per session.

    Tests may add runs and studies beside it and delete a file that the
    study writes again, but leave its finished runs as they are.

    Returns:
        tuple[Path, Path, str]: The study file, its work dir and what the
        study printed.
    """
    import study_configs
    return study_configs.train_tiny_study(
        tmp_path_factory.mktemp('study'), synthetic_infos)
