"""One run of a study in a process of its own.

    python -m projects.bevscope.studies --run-one SPEC [--log LOG]

trains and tests the run ``SPEC`` (one entry of ``load_study(...)
['specs']`` as JSON) and writes its JSON (:func:`~.runner.run_one`);
:func:`~.runner.run_study` starts one such process per run, on this
machine or as a Slurm job (:func:`~.runner.run_command`).
"""
import argparse
import json
from typing import Optional, Sequence

from .runner import redirect_output, run_one


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Parse ``--run-one SPEC [--log LOG]`` and run the spec.

    Args:
        argv (Sequence[str], optional): The arguments. Defaults to None
            (``sys.argv[1:]``).
    """
    parser = argparse.ArgumentParser(
        prog='python -m projects.bevscope.studies',
        description='Train and test one run of a study, write its JSON')
    parser.add_argument(
        '--run-one',
        required=True,
        metavar='SPEC',
        help='the run as JSON, one entry of load_study(...)["specs"]')
    parser.add_argument(
        '--log', help='append this process\'s output to this file')
    args = parser.parse_args(argv)
    if args.log:
        redirect_output(args.log)
    run_one(json.loads(args.run_one))


if __name__ == '__main__':
    main()
