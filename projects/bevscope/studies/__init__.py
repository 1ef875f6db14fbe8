"""Studies: configs x seeds at one budget, trained, tested and tabulated
with mean and spread (docs/studies.md; ``tools/study.py`` is the command).

:mod:`.spec` reads a study file into one spec per run and seed,
:mod:`.runner` trains and tests the runs (processes of this machine or
Slurm jobs through submitit; ``python -m projects.bevscope.studies
--run-one SPEC`` is one run), :mod:`.stats` holds the seed statistics and
the claims' verdicts, :mod:`.report` the Markdown tables and learning
curves. Nothing else in the package imports this one.
"""
from .report import (build_curves_report, build_report, collect, judge_claim,
                     write_report)
from .runner import (LAUNCHERS, SLURM_DEFAULTS, reuse_result, run_command,
                     run_config, run_one, run_study)
from .spec import (StudyError, load_result, load_study, run_settings, same_run,
                   select_specs, slug)
from .stats import (format_cell, format_diffs, judge, judge_paired, paired,
                    parse_key, summarize)

__all__ = [
    'LAUNCHERS', 'SLURM_DEFAULTS', 'StudyError', 'build_curves_report',
    'build_report', 'collect', 'format_cell', 'format_diffs', 'judge',
    'judge_claim', 'judge_paired', 'load_result', 'load_study', 'paired',
    'parse_key', 'reuse_result', 'run_command', 'run_config', 'run_one',
    'run_settings', 'run_study', 'same_run', 'select_specs', 'slug',
    'summarize', 'write_report'
]
