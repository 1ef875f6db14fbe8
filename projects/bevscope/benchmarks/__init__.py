"""Benchmarks: what the model and its losses cost, and what they measure.

:mod:`.timing` holds the clocks, timed repetitions and interleaved rounds,
:mod:`.profiler` the torch profiler's table; :mod:`.model_inputs`,
:mod:`.model_step` and :mod:`.model_report` are the model benchmark
(``tools/benchmark.py``), :mod:`.ssim_variants` and :mod:`.loss_step` the
loss benchmark (``tools/benchmark_losses.py``; docs/benchmarks.md), and
:mod:`.scale_scan` the losses at the synthetic world's true geometry
scaled by k (``tools/scale_scan.py``; docs/losses.md). The package sits on
top of the plugin: nothing else in it imports this one.
"""
from .loss_step import (LOSS_FOOTNOTE, LOSSES, loss_header, loss_row,
                        loss_worker_options, make_inputs, measure_losses,
                        run_loss_worker, time_variants)
from .model_inputs import (BOXES_PER_CLASS, FRAME_KEYS, frame_time,
                           history_ids, rig_batch, samples)
from .model_report import depth_only, profile_sections, report
from .model_step import (VARIANTS, config_name, default_sizes,
                         load_benchmark_config, measure_model,
                         model_worker_command, parse_size, plan,
                         run_model_worker)
from .profiler import top_operators
from .scale_scan import (losses_at_scale, pose_errors, scan_checkpoint,
                         scan_indices, scan_modes, true_geometry)
from .ssim_variants import (FivePassSSIM, OnePassSSIM, build_loss, ssim_errors,
                            ssim_variants)
from .timing import CLOCKS, max_rss_mib, round_orders, timed, timed_pair

__all__ = [
    'BOXES_PER_CLASS', 'CLOCKS', 'FRAME_KEYS', 'LOSSES', 'LOSS_FOOTNOTE',
    'VARIANTS', 'FivePassSSIM', 'OnePassSSIM', 'build_loss', 'config_name',
    'default_sizes', 'depth_only', 'frame_time', 'history_ids',
    'load_benchmark_config', 'losses_at_scale', 'loss_header', 'loss_row',
    'loss_worker_options', 'make_inputs', 'max_rss_mib', 'measure_losses',
    'measure_model', 'model_worker_command', 'parse_size', 'plan',
    'pose_errors', 'profile_sections', 'report', 'rig_batch', 'round_orders',
    'run_loss_worker', 'run_model_worker', 'samples', 'scan_checkpoint',
    'scan_indices', 'scan_modes', 'ssim_errors', 'ssim_variants',
    'time_variants', 'timed', 'timed_pair', 'top_operators', 'true_geometry'
]
