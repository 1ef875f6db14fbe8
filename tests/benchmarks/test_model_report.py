"""The model benchmark's report, against hand-written text."""
from projects.bevscope.benchmarks import depth_only, profile_sections, report

COMMON = dict(size='64x96', cameras=6, clock='cpu')


def test_table_and_ratios_over_camera_only():
    results = [
        dict(
            COMMON,
            name='camera-only',
            variant='camera-only',
            params=1.5,
            infer=0.25),
        dict(
            COMMON,
            name='bevdet4d',
            variant='bev',
            params=2.0,
            infer=0.5,
            cached=0.125)
    ]
    assert report(results, 'cpu').splitlines() == [
        'device: cpu, cpu time, one sample = 6 cameras',
        '     size     variant        params M         infer s'
        '        cached s',
        '    64x96 camera-only           1.500           0.250'
        '               -',
        '    64x96    bevdet4d           2.000           0.500'
        '           0.125',
        'over camera-only fusion (cached: with the history cache):',
        # the cached inference over camera-only's inference
        '    64x96    bevdet4d infer x2.00  cached x0.50  cache saves x4.00',
    ]


def test_amp_rows_report_float32_over_amp():
    common = dict(
        COMMON, params=1.0, infer=0.5, amp='bf16: native bf16 (avx512_bf16)')
    results = [
        dict(
            common,
            name='camera-only',
            variant='camera-only',
            train=2.0,
            train_amp=1.0),
        dict(
            common,
            name='bevformer_synthetic',
            variant='bev',
            train=3.0,
            train_amp=2.0)
    ]
    lines = report(results, 'cpu').splitlines()
    assert lines[-3:] == [
        'mixed precision over float32, the same step in interleaved rounds '
        '(bf16: native bf16 (avx512_bf16)):',
        '    64x96         camera-only train x2.00 faster',
        '    64x96 bevformer_synthetic train x1.50 faster',
    ]


def test_joint_config_against_its_depth_only_config():
    depth = dict(COMMON, name='bevformer_synthetic', variant='bev', infer=0.4)
    joint = dict(
        COMMON,
        name='bevformer_det_synthetic',
        variant='bev',
        detection=True,
        infer=0.6)
    cam = dict(COMMON, name='camera-only', variant='camera-only', infer=0.2)
    other_size = dict(depth, size='352x640')
    assert depth_only(joint, [cam, other_size, depth]) is depth
    assert depth_only(joint, [cam, other_size]) is None
    lines = report([cam, depth, joint], 'cpu').splitlines()
    assert lines[-2:] == [
        'joint depth + detection over the same model without its det_head:',
        '    64x96 bevformer_det_synthetic infer x1.50  (over '
        'bevformer_synthetic)',
    ]
    # no depth-only config measured: no joint section
    assert 'joint depth' not in report([cam, joint], 'cpu')


def test_profile_sections_take_the_tables_out():
    results = [
        dict(size='64x96', name='camera-only', profile=dict(infer='T1')),
        dict(
            size='64x96', name='bevdet', profile=dict(infer='T2', train='T3')),
        dict(size='64x96', name='bevdet4d')
    ]
    assert profile_sections(results) == [
        '\n64x96 camera-only infer, top operators by self time:\nT1',
        '\n64x96 bevdet infer, top operators by self time:\nT2',
        '\n64x96 bevdet train, top operators by self time:\nT3',
    ]
    assert not any('profile' in r for r in results)
