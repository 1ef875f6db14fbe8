"""Video frames: sizes fitted to the first frame's, files written whole."""
import os

import cv2
import numpy as np

from projects.bevscope.visualization import Video, fit_frame


def test_video_frames_of_another_size_are_fitted():
    first = np.full((10, 20, 3), 50, np.uint8)
    same = fit_frame(first, (10, 20))
    assert same is first
    small = fit_frame(np.full((6, 20, 3), 90, np.uint8), (10, 20))
    assert small.shape == (10, 20, 3)
    assert (small[:6] == 90).all() and (small[6:] == 0).all()
    # one more title line: shrunk to fit, nothing cut off
    tall = np.full((20, 20, 3), 200, np.uint8)
    fitted = fit_frame(tall, (10, 20))
    assert fitted.shape == (10, 20, 3)
    assert (fitted[:, :10] == 200).all() and (fitted[:, 10:] == 0).all()


def test_a_video_is_written_whole_or_not_at_all(tmp_path):
    frames = [np.full((9, 15, 3), 40 * k, np.uint8) for k in range(3)]
    video = Video(str(tmp_path / 'scene'), 'mp4', fps=2.0)
    for frame in frames:
        video.add(frame)
    # until closed, under a hidden temporary name
    assert not (tmp_path / 'scene.mp4').exists()
    assert [n[0] for n in os.listdir(tmp_path)] == ['.']
    path = video.close()
    assert sorted(os.listdir(tmp_path)) == ['scene.mp4']
    capture = cv2.VideoCapture(path)
    assert capture.get(cv2.CAP_PROP_FRAME_COUNT) == 3
    assert capture.get(cv2.CAP_PROP_FRAME_WIDTH) == 16  # padded to even
    gif = Video(str(tmp_path / 'other'), 'gif', fps=2.0)
    gif.add(frames[0])
    assert gif.close().endswith('other.gif')
    half = Video(str(tmp_path / 'half'), 'mp4', fps=2.0)
    half.add(frames[0])
    half.discard()
    assert sorted(os.listdir(tmp_path)) == ['other.gif', 'scene.mp4']
