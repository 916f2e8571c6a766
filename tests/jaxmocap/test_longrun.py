"""Long recordings are streamed: reading one chunk by chunk holds one chunk, not the recording.

150 stereo frames of 640x480 (about 275 MB decoded) are written with RecordingWriter and read
back with ``Recording.iter_chunks`` (what :func:`jaxmocap.track` uses); the resident set size
(from /proc/self/statm) may grow by at most a few chunks (one chunk of 8 frames is 15 MB),
far below what holding the frames would take. The frames read are checked against those
written (the reference), so the reader cannot skip work to save memory.
"""

import os

import numpy as np
import pytest

from jaxmocap._recording import RecordingWriter, open_recording
from jaxmocap.cameras import armar_head_rig


FRAMES = 150
CHUNK = 8


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _frame(k: int, w: int, h: int) -> np.ndarray:
    """A cheap, compressible, frame-specific image (a moving bar on grey)."""
    img = np.full((h, w, 3), 90, np.uint8)
    x = (7 * k) % (w - 20)
    img[:, x : x + 20] = (200, (3 * k) % 256, 40)
    return img


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs Linux /proc")
def test_streaming_a_long_recording_keeps_memory_flat(tmp_path):
    rig = armar_head_rig()
    w, h = rig.left.image_size
    out = tmp_path / "long"
    with RecordingWriter(out, rig, 30.0) as wr:
        for k in range(FRAMES):
            img = _frame(k, w, h)
            wr.add(img, img[:, ::-1])
    rec = open_recording(out)
    assert rec.num_frames == FRAMES
    decoded_mb = FRAMES * 2 * w * h * 3 / 2**20
    chunk_mb = CHUNK * 2 * w * h * 3 / 2**20
    base = None
    peak = 0.0
    seen = 0
    for first, lefts, rights in rec.iter_chunks(CHUNK):
        assert first == seen and lefts.shape == (min(CHUNK, FRAMES - seen), h, w, 3)
        for i in (0, lefts.shape[0] - 1):
            np.testing.assert_array_equal(lefts[i], _frame(first + i, w, h))
            np.testing.assert_array_equal(rights[i], _frame(first + i, w, h)[:, ::-1])
        seen += lefts.shape[0]
        rss = _rss_mb()
        if base is None:  # after the first chunk: the reader's steady state
            base = rss
        peak = max(peak, rss)
        del lefts, rights
    assert seen == FRAMES
    growth = peak - base
    assert growth < 3 * chunk_mb, f"RSS grew by {growth:.0f} MB while streaming (chunk {chunk_mb:.0f} MB)"
    assert growth < 0.2 * decoded_mb
