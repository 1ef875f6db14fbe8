"""A LogProcessor that prints small loss terms readably."""
import re
from typing import Tuple

from mmdet3d.registry import LOG_PROCESSORS
from mmengine.runner import LogProcessor


@LOG_PROCESSORS.register_module()
class LossDigitsLogProcessor(LogProcessor):
    """mmengine's LogProcessor with loss terms in significant digits.

    mmengine prints every float with ``num_digits`` decimals, so terms of
    weight 1e-3 and 1e-4 (smoothness ~2e-5, depth consistency ~7e-5, pose
    consistency ~2e-7 on the synthetic world) read ``0.0000`` for the whole
    run. This processor prints every logged value whose name contains
    ``loss`` with ``num_digits`` significant digits instead (``0.03751``,
    ``2.483e-07``); the learning rate, times and metrics as mmengine does.
    What goes to the visualizer backends (full floats) is unchanged.

    Args:
        num_digits (int): Significant digits of the loss terms (decimals of
            the other values, as in mmengine). Defaults to 4.
        **kwargs: :class:`mmengine.runner.LogProcessor` arguments.
    """

    def __init__(self, num_digits: int = 4, **kwargs) -> None:
        super().__init__(num_digits=num_digits, **kwargs)

    def get_log_after_iter(self, runner, batch_idx: int,
                           mode: str) -> Tuple[dict, str]:
        """mmengine's log of an iteration, loss terms re-formatted."""
        tag, log_str = super().get_log_after_iter(runner, batch_idx, mode)
        return tag, self.significant_losses(tag, log_str, mode)

    def significant_losses(self, tag: dict, log_str: str, mode: str) -> str:
        """Re-format the loss values of a log line.

        Args:
            tag (dict): The logged values (names, possibly ``mode/``
                prefixed).
            log_str (str): mmengine's line, ``name: value`` items.
            mode (str): 'train', 'val' or 'test'.

        Returns:
            str: The line with each ``loss`` value in significant digits.
        """
        for key, value in tag.items():
            name = key[len(mode) + 1:] if key.startswith(f'{mode}/') else key
            if 'loss' not in name or not isinstance(value, float):
                continue
            fixed = f'{name}: {value:.{self.num_digits}f}'
            log_str = re.sub(r'(?<![\w/.])' + re.escape(fixed) + r'(?![\d])',
                             f'{name}: {value:.{self.num_digits}g}', log_str)
        return log_str
