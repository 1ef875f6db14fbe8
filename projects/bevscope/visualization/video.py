"""Frames in order to an MP4 (OpenCV) or a GIF (Pillow), atomically."""
from typing import List, Sequence

import cv2
import numpy as np

from ..utils.fileio import atomic_path


def fit_frame(frame: np.ndarray, size: Sequence[int]) -> np.ndarray:
    """``frame`` in a black (H, W) canvas, top-left, shrunk to fit.

    Args:
        frame (np.ndarray): (h, w, 3) uint8 RGB.
        size (Sequence[int]): ``(H, W)`` of the result.

    Returns:
        np.ndarray: (H, W, 3) uint8; ``frame`` itself if it is that size.
    """
    height, width = size
    if frame.shape[:2] == (height, width):
        return frame
    scale = min(1.0, height / frame.shape[0], width / frame.shape[1])
    if scale < 1:
        frame = cv2.resize(
            frame, (max(1, int(
                frame.shape[1] * scale)), max(1, int(frame.shape[0] * scale))),
            interpolation=cv2.INTER_AREA)
    canvas = np.zeros((height, width, 3), np.uint8)
    canvas[:frame.shape[0], :frame.shape[1]] = frame
    return canvas


class Video:
    """Frames appended in order to an MP4 (OpenCV) or a GIF (Pillow).

    The file is written under a temporary name
    (:func:`~projects.bevscope.utils.fileio.atomic_path`); :meth:`close`
    renames it.

    Args:
        path (str): Final path without extension.
        fmt (str): ``'mp4'`` or ``'gif'``; mp4 falls back to gif where
            OpenCV has no mp4 encoder.
        fps (float): Frames per second.
    """

    def __init__(self, path: str, fmt: str, fps: float) -> None:
        self.base, self.fmt, self.fps = path, fmt, fps
        self.writer = None
        self.frames: List[np.ndarray] = []
        self.staged = None  # the open atomic_path of the mp4
        self.size = None

    def add(self, frame: np.ndarray) -> None:
        """Append an RGB frame.

        Odd sizes are padded by a black row / column (video encoders work
        on even sizes). A frame of another size than the first (a title
        that wraps onto one more line) is fitted into the first's size,
        shrunk if it is larger, and padded with black.
        """
        frame = np.pad(frame, ((0, frame.shape[0] % 2),
                               (0, frame.shape[1] % 2), (0, 0)))
        if self.size is None:
            self.size = frame.shape[:2]
        frame = fit_frame(frame, self.size)
        if self.fmt == 'mp4' and self.writer is None:
            self.staged = atomic_path(f'{self.base}.mp4')
            tmp = self.staged.__enter__()
            h, w = frame.shape[:2]
            self.writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*'mp4v'),
                                          self.fps, (w, h))
            if not self.writer.isOpened():
                self.writer = None
                self.discard()
                self.fmt = 'gif'
        if self.writer is not None:
            self.writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        else:
            self.frames.append(frame)

    def close(self) -> str:
        """Finish the file and move it into place; return its path."""
        final = f'{self.base}.{self.fmt}'
        if self.writer is not None:
            self.writer.release()
            self.writer = None
            staged, self.staged = self.staged, None
            staged.__exit__(None, None, None)
            return final
        from PIL import Image
        pics = [Image.fromarray(f) for f in self.frames]
        with atomic_path(final) as tmp:
            pics[0].save(
                tmp,
                format='GIF',
                save_all=True,
                append_images=pics[1:],
                duration=int(round(1000 / self.fps)),
                loop=0)
        return final

    def discard(self) -> None:
        """Drop a half-written file."""
        if self.writer is not None:
            self.writer.release()
            self.writer = None
        if self.staged is not None:
            staged, self.staged = self.staged, None
            err = OSError('video discarded')
            staged.__exit__(OSError, err, None)
