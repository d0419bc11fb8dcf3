"""Frame sequences: one interface for the synthetic camera and real video.

As in pims, every source is a ``FrameSequence``: ``len(seq)``,
``seq.get_frame(i)``, ``seq.frame_shape``, ``seq.pixel_type``,
``seq.frame_interval_s`` and iteration (sequential, one frame at a time; the
fast path for tracking). Frames come out as 2-D uint8 grey arrays whatever
the file holds (colour is converted with OpenCV's BGR weights). Deeper data
is scaled by one factor for the whole sequence, never frame by frame:
16-bit files by their bit depth (``bit_depth``: given, or detected from the
first frame as the smallest of 8, 10, 12, 14, 16 bits that holds its values,
so 12-bit data in 16-bit files is not taken as nearly black; a warning says
what was assumed), float frames by 255 when the first frame lies in [0, 1],
else as grey levels. Values beyond the range are clipped, with one warning.

Public API
----------
FrameSequence                       the abstract interface
ArrayFrames(frames, frame_interval_s=0.02, bit_depth=None)  an in-memory stack
SyntheticVideo(pos_m, tracer, camera, vel_m_s)  the synthetic camera
VideoReader(path)                   AVI/MP4/MOV/... through cv2.VideoCapture
ImageSequenceReader(path, bit_depth=None)  a folder of PNG/TIFF/JPEG or a TIFF stack
open_frames(path, bit_depth=None) -> FrameSequence  picks the reader from the path
write_video(frames, path, fps=50)   MP4/AVI/MOV, or a folder of PNGs
to_grey_u8(frame) -> (H, W) uint8

Errors: a missing path raises FileNotFoundError, an unreadable, corrupt or
empty file ValueError naming the file. A truncated video yields the frames
that could be read, then warns (``TruncatedVideoWarning``) with the frame
where it stopped; ``reader.stopped_at`` keeps that index.
"""

from __future__ import annotations

import abc
import os
import re
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from .settings import FRAME_INTERVAL_S

__all__ = ["FrameSequence", "ArrayFrames", "SyntheticVideo", "VideoReader",
           "ImageSequenceReader", "open_frames", "write_video", "to_grey_u8",
           "TruncatedVideoWarning", "BitDepthWarning", "VIDEO_SUFFIXES", "IMAGE_SUFFIXES",
           "detect_bit_depth"]

VIDEO_SUFFIXES = (".avi", ".mp4", ".mov", ".mkv", ".m4v", ".wmv", ".mpg", ".mpeg")
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")


class TruncatedVideoWarning(UserWarning):
    """A video ended before the number of frames its header announced."""


class BitDepthWarning(UserWarning):
    """The bit depth or value range of the frames was assumed, or looks wrong."""


_DEPTHS = (8, 10, 12, 14, 16)


def detect_bit_depth(frame) -> int | None:
    """Bit depth of integer data: the smallest of 8, 10, 12, 14, 16 holding its
    largest value (None for float data, 8 for uint8)."""
    a = np.asarray(frame)
    if a.dtype == np.uint8:
        return 8
    if a.dtype.kind not in "ui":
        return None
    top = int(a.max()) if a.size else 0
    for d in _DEPTHS:
        if top <= 2 ** d - 1:
            return d
    return 16


def _check_bit_depth(bit_depth):
    if bit_depth is not None and (not isinstance(bit_depth, (int, np.integer))
                                  or not 1 <= bit_depth <= 16):
        raise ValueError(f"bit_depth = {bit_depth!r} is not allowed: None (detect) or an int "
                         "in 1..16")


class _Scaler:
    """One grey-level scale for a whole sequence, fixed from its first frame."""

    def __init__(self, first, bit_depth=None, source="frames"):
        _check_bit_depth(bit_depth)
        a = np.asarray(first)
        self.kind = a.dtype.kind
        self.source = source
        self.warned_clip = False
        self.bit_depth = bit_depth
        self.float_scale = None
        if a.dtype == np.uint8 or self.kind not in "uif":
            return
        if self.kind == "f":
            top = float(np.nanmax(a)) if a.size else 0.0
            if bit_depth is not None:
                self.float_scale = 255.0 / (2 ** bit_depth - 1)
            else:
                self.float_scale = 255.0 if top <= 1.0 else 1.0
                if top > 255.0:
                    warnings.warn(f"{source}: float frames with values up to {top:g}, beyond "
                                  "0..1 and 0..255; taken as grey levels 0..255 and clipped "
                                  "(give --bit-depth for the range)", BitDepthWarning,
                                  stacklevel=3)
            return
        if bit_depth is None:
            self.bit_depth = detect_bit_depth(a)
            if a.dtype.itemsize > 1 and self.bit_depth < 8 * a.dtype.itemsize:
                warnings.warn(f"{source}: {8 * a.dtype.itemsize}-bit frames whose values reach "
                              f"{int(a.max())}: taken as {self.bit_depth}-bit data (give "
                              "--bit-depth to override)", BitDepthWarning, stacklevel=3)
        elif int(a.max()) < 2 ** (bit_depth - 4):
            warnings.warn(f"{source}: values reach only {int(a.max())} of {2 ** bit_depth - 1} "
                          f"({bit_depth}-bit): the frames will look nearly black; is the bit "
                          "depth right?", BitDepthWarning, stacklevel=3)

    def __call__(self, a):
        if a.dtype == np.uint8:
            return a
        if a.dtype.kind == "f":
            scale = self.float_scale if self.float_scale is not None else (
                255.0 if np.nanmax(a) <= 1.0 else 1.0)
            v = np.rint(np.nan_to_num(a, nan=0.0) * scale)
        else:
            depth = self.bit_depth or 16
            top = 2 ** depth - 1
            if not self.warned_clip and a.size and int(a.max()) > top:
                self.warned_clip = True
                warnings.warn(f"{self.source}: values up to {int(a.max())} exceed the "
                              f"{depth}-bit range; clipped", BitDepthWarning, stacklevel=3)
            v = np.rint(np.minimum(a, top).astype(np.float32) * (255.0 / top))
        if not self.warned_clip and (v.max() > 255 or v.min() < 0):
            self.warned_clip = True
            warnings.warn(f"{self.source}: values outside the grey range; clipped",
                          BitDepthWarning, stacklevel=3)
        return np.clip(v, 0, 255).astype(np.uint8)


def to_grey_u8(frame, scaler=None) -> np.ndarray:
    """Any image array -> (H, W) uint8 grey (``scaler``: a sequence's fixed scale)."""
    import cv2

    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim == 3 and a.shape[2] in (3, 4):
        if a.dtype not in (np.uint8, np.uint16, np.float32):
            a = a.astype(np.float32)
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if a.ndim != 2:
        raise ValueError(f"frame has shape {a.shape}; allowed: (H, W) grey or (H, W, 3|4) colour")
    if a.dtype == np.uint8:
        return a
    if scaler is None:
        scaler = _Scaler(a, None if a.dtype.kind == "f" else 8 * a.dtype.itemsize)
    return scaler(a)


class FrameSequence(abc.ABC):
    """A sequence of grey uint8 frames (the pims reader interface)."""

    frame_interval_s: float = FRAME_INTERVAL_S

    @abc.abstractmethod
    def __len__(self) -> int: ...

    @abc.abstractmethod
    def get_frame(self, i: int) -> np.ndarray:
        """Frame ``i`` as (H, W) uint8."""

    @property
    @abc.abstractmethod
    def frame_shape(self) -> tuple[int, int]: ...

    @property
    def pixel_type(self):
        return np.uint8

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(len(self)):
            yield self.get_frame(i)

    def __getitem__(self, i: int) -> np.ndarray:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"frame {i} out of range 0..{n - 1}")
        return self.get_frame(i % n)


class ArrayFrames(FrameSequence):
    """Frames already in memory: (T, H, W) array or a list of frames."""

    def __init__(self, frames, frame_interval_s: float = FRAME_INTERVAL_S,
                 bit_depth: int | None = None):
        self._frames = frames
        self.frame_interval_s = frame_interval_s
        if len(frames) == 0:
            raise ValueError("ArrayFrames got no frames")
        self._scale = _Scaler(frames[0], bit_depth, "frames")

    def __len__(self):
        return len(self._frames)

    def get_frame(self, i):
        return to_grey_u8(self._frames[i], self._scale)

    @property
    def frame_shape(self):
        return tuple(np.shape(self._frames[0])[:2])


class SyntheticVideo(FrameSequence):
    """The synthetic camera as a frame sequence (``vision.render_frames``).

    Iteration streams ``render_frames``; ``get_frame(i)`` renders frame i
    alone (the same frame: noise is seeded per frame). ``truth_px`` is the
    exact tracer position (T, 2) px.
    """

    def __init__(self, pos_m, tracer=0, camera=None, vel_m_s=None):
        from .camera import Camera, _check_positions

        self.camera = Camera() if camera is None else camera
        self._pos, self._vel = _check_positions(pos_m, vel_m_s, tracer, self.camera)
        self.tracer = tracer
        self.frame_interval_s = self.camera.frame_interval_s

    def __len__(self):
        return self._pos.shape[0]

    def __iter__(self):
        from .camera import render_frames

        return render_frames(self._pos, self.tracer, self.camera, self._vel)

    def get_frame(self, i):
        from .camera import render_frames

        vel = None if self._vel is None else self._vel[i:i + 1]
        return next(render_frames(self._pos[i:i + 1], self.tracer, self.camera, vel,
                                  first_frame=i))

    @property
    def frame_shape(self):
        return (self.camera.height, self.camera.width)

    @property
    def truth_px(self) -> np.ndarray:
        from .camera import tracer_truth_px

        return tracer_truth_px(self._pos, self.tracer, self.camera)


class VideoReader(FrameSequence):
    """A video file read through ``cv2.VideoCapture`` (AVI, MP4, MOV, ...).

    ``len`` is the frame count in the header until the video has been read
    to its end, then the number actually read. ``frame_interval_s`` is
    1 / fps from the header (0.02 s when the header has none).
    """

    def __init__(self, path):
        import cv2

        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"no such video file: {self.path}")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise ValueError(f"cannot open video {self.path}: not a video OpenCV can read "
                             "(corrupt, empty or unknown codec)")
        self._n_header = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
        self.frame_interval_s = 1.0 / fps if 0 < fps < 1e5 else FRAME_INTERVAL_S
        ok, frame = cap.read()
        cap.release()
        if not ok or frame is None:
            raise ValueError(f"cannot read any frame from video {self.path} (corrupt or empty)")
        self._shape = frame.shape[:2]
        self._n_read: int | None = None
        self.stopped_at: int | None = None

    def __len__(self):
        return self._n_read if self._n_read is not None else max(self._n_header, 1)

    @property
    def frame_shape(self):
        return self._shape

    def __iter__(self):
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        n = 0
        try:
            while True:
                ok, frame = cap.read()
                if not ok or frame is None:
                    break
                n += 1
                yield to_grey_u8(frame)
        finally:
            cap.release()
        self._n_read = n
        if self._n_header and n < self._n_header:
            self.stopped_at = n
            warnings.warn(f"{self.path}: video stopped at frame {n} of {self._n_header} "
                          f"announced (truncated or corrupt); {n} frames were read",
                          TruncatedVideoWarning, stacklevel=2)

    def get_frame(self, i):
        import cv2

        cap = cv2.VideoCapture(str(self.path))
        try:
            cap.set(cv2.CAP_PROP_POS_FRAMES, int(i))
            ok, frame = cap.read()
        finally:
            cap.release()
        if not ok or frame is None:
            raise ValueError(f"cannot read frame {i} from video {self.path}")
        return to_grey_u8(frame)


def _natural_key(p: Path):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


class ImageSequenceReader(FrameSequence):
    """A folder of images (PNG, TIFF, JPEG, BMP; sorted by name, numbers
    numerically) or one multi-page TIFF stack."""

    def __init__(self, path, frame_interval_s: float = FRAME_INTERVAL_S,
                 bit_depth: int | None = None):
        import cv2

        self.path = Path(path)
        self.frame_interval_s = frame_interval_s
        if not self.path.exists():
            raise FileNotFoundError(f"no such image folder or file: {self.path}")
        self._stack = None
        if self.path.is_dir():
            self.files = sorted((p for p in self.path.iterdir()
                                 if p.suffix.lower() in IMAGE_SUFFIXES), key=_natural_key)
            if not self.files:
                raise ValueError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in folder {self.path}")
        else:
            ok, pages = cv2.imreadmulti(str(self.path), flags=cv2.IMREAD_UNCHANGED)
            if not ok or not pages:
                raise ValueError(f"cannot read image file {self.path} (corrupt, empty or "
                                 "not an image)")
            self.files = [self.path] * len(pages)
            self._stack = pages
        self._scale = _Scaler(self._raw(0), bit_depth, str(self.path))
        self.bit_depth = self._scale.bit_depth
        self._shape = self.get_frame(0).shape

    def __len__(self):
        return len(self.files)

    @property
    def frame_shape(self):
        return self._shape

    def _raw(self, i):
        import cv2

        if self._stack is not None:
            return self._stack[i]
        f = self.files[i]
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"cannot read image {f} (corrupt or not an image)")
        return img

    def get_frame(self, i):
        return to_grey_u8(self._raw(i), self._scale)


def open_frames(path, frame_interval_s: float | None = None,
                bit_depth: int | None = None) -> FrameSequence:
    """A FrameSequence for a video file, an image folder or a TIFF stack/image.

    ``bit_depth``: of 16-bit or float images (None: detected, see the module
    docstring); videos are 8-bit.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no such file or folder: {p}")
    _check_bit_depth(bit_depth)
    if p.is_dir() or p.suffix.lower() in IMAGE_SUFFIXES:
        seq = ImageSequenceReader(p, bit_depth=bit_depth)
    else:
        seq = VideoReader(p)
    if frame_interval_s is not None:
        seq.frame_interval_s = frame_interval_s
    return seq


def open_video_writer(path, codec: str, fps: float, size: tuple[int, int]):
    """A colour ``cv2.VideoWriter`` for ``codec`` (a fourcc) and ``size`` = (width, height) px.

    Probing a codec this OpenCV build lacks prints to stderr from C code;
    that is silenced here, and the caller asks ``isOpened()``.
    """
    import cv2

    devnull, saved = os.open(os.devnull, os.O_WRONLY), os.dup(2)
    os.dup2(devnull, 2)
    try:
        return cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), fps, size, True)
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def write_video(frames: Iterable[np.ndarray], path, fps: float = 50.0,
                progress: bool = False, total: int | None = None) -> int:
    """Write frames to a video file any player opens, or to a folder of PNGs.

    ``.mp4``/``.mov``/``.m4v`` use H.264 ('avc1') when this OpenCV has it,
    else MPEG-4 part 2 ('mp4v'); ``.avi`` Motion-JPEG; ``.mkv`` 'mp4v'. A
    path without a video suffix is a folder that gets frame_000000.png, ...
    Returns the number of frames written.
    """
    import cv2

    p = Path(path)
    it = iter(frames)
    if progress:
        from tqdm.auto import tqdm

        it = iter(tqdm(it, total=total, unit="frame", desc=f"write {p.name}"))
    n = 0
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        p.mkdir(parents=True, exist_ok=True)
        for frame in it:
            if not cv2.imwrite(str(p / f"frame_{n:06d}.png"), frame):
                raise ValueError(f"cannot write {p / f'frame_{n:06d}.png'}")
            n += 1
        return n
    first = next(it, None)
    if first is None:
        raise ValueError(f"no frames to write to {p}")
    h, w = first.shape[:2]
    suffix = p.suffix.lower()
    codecs = {".avi": ["MJPG"], ".mkv": ["mp4v"]}.get(suffix, ["avc1", "mp4v"])
    writer = None
    for codec in codecs:
        wr = open_video_writer(p, codec, fps, (w, h))
        if wr.isOpened():
            writer = wr
            break
        wr.release()
    if writer is None:
        raise ValueError(f"cannot open a video writer for {p} (tried codecs {codecs})")
    try:
        for frame in ([first] if first is not None else []):
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame)
            n += 1
        for frame in it:
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame)
            n += 1
    finally:
        writer.release()
    return n
