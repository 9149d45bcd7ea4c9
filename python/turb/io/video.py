"""Video-container output (.mkv, .mp4) through PyAV (PyPI ``av``, which ships FFmpeg).

Codecs
------
``ffv1`` (``.mkv`` only, the default there)
    Lossless: the decoded frames equal the 8- or 16-bit integer frames written,
    exactly. ``bit_depth`` 8 or 16. Multi-threaded through FFV1 slices.
``h264`` (``.mp4`` default, also ``.mkv``)
    libx264 with ``crf`` (0..51, default 18; lower is better). ``crf > 0``: YUV
    4:2:0 (4:4:4 when a side is odd), BT.601 limited range (tagged), the format every
    player decodes; lossy. ``crf = 0``: libx264rgb in RGB 4:4:4, lossless for
    the 8-bit RGB frames (High 4:4:4 Predictive profile: FFmpeg-based players
    such as mpv, VLC and ffplay decode it, browsers may not). 8-bit only.

Float -> integer
----------------
A float frame ``v`` (H, W, C), meant to be in [0, 1] like the frames of
``turb video``, is stored as ``round(clip(v, 0, 1) * (2**bit_depth - 1))``
(the product in float32, rounded half to even), the same rule as the 8-bit
PNG output. NaN is stored as 0.
C = 1 is grey (``h264``: repeated into R, G, B), 3 is RGB, 4 is RGBA (``ffv1``
keeps the alpha; ``h264`` drops it).

Licence
-------
PyAV itself is BSD-3-Clause. Its binary wheels bundle FFmpeg's libraries, built
LGPL-3.0-or-later (``--enable-version3``), linked with libx264 and libx265,
which are GPL-2.0-or-later, among others; anyone who redistributes the wheel
(or a bundle that contains it) takes on those licences. libturb does not
bundle it: ``av`` is only imported when a container is written.
"""

from __future__ import annotations

import json
import os
from typing import Mapping, Optional

import numpy as np

from .atomic import commit, discard, make_temporary

CONTAINERS = {".mkv": ("ffv1", "h264"), ".mp4": ("h264",)}
DEFAULT_CODEC = {".mkv": "ffv1", ".mp4": "h264"}
#: extensions that look like a video but that this module does not write
OTHER_VIDEO_EXT = (".avi", ".mov", ".webm", ".m4v", ".ts", ".flv", ".wmv", ".mpg", ".mpeg", ".ogv")


def is_container(path) -> bool:
    """True when ``path`` names a container this module writes (.mkv, .mp4)."""
    return os.path.splitext(os.fspath(path))[1].lower() in CONTAINERS


def check_container_args(path, codec: Optional[str] = None, crf: Optional[int] = None, bit_depth: int = 8,
                         fps: float = 25.0) -> str:
    """Validate the container arguments (before any device work); return the codec.

    Raises
    ------
    ValueError
        Unknown extension, a codec the container cannot hold, ``crf`` outside
        0..51 or given for ``ffv1``, ``bit_depth`` not 8/16 (16 only for ``ffv1``),
        ``fps`` outside (0, 1000].
    ImportError
        PyAV (``av``) is not installed.
    """
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in CONTAINERS:
        raise ValueError(f"output {os.fspath(path)!r}: unknown video container {ext or '(none)'!r}; "
                         f"supported: {', '.join(CONTAINERS)}")
    c = DEFAULT_CODEC[ext] if codec is None else str(codec).lower()
    if c not in ("ffv1", "h264"):
        raise ValueError(f"codec = {codec!r}: must be ffv1 or h264")
    if c not in CONTAINERS[ext]:
        raise ValueError(f"codec = {c!r} cannot go into {ext}: {ext} takes {', '.join(CONTAINERS[ext])}"
                         + (" (use .mkv for ffv1)" if c == "ffv1" else ""))
    if crf is not None:
        if c != "h264":
            raise ValueError(f"crf = {crf}: only for codec h264 (ffv1 is always lossless)")
        if isinstance(crf, bool) or not isinstance(crf, (int, np.integer)) or not 0 <= crf <= 51:
            raise ValueError(f"crf = {crf!r}: must be an integer in 0..51 (0 = lossless RGB)")
    if bit_depth not in (8, 16):
        raise ValueError(f"bit_depth = {bit_depth!r}: must be 8 or 16")
    if bit_depth == 16 and c != "ffv1":
        raise ValueError("bit_depth = 16: only for codec ffv1 (h264 here is 8-bit)")
    if not (isinstance(fps, (int, float, np.integer, np.floating)) and 0 < float(fps) <= 1000):
        raise ValueError(f"fps = {fps!r}: must be in (0, 1000]")
    try:
        import av  # noqa: F401
    except ImportError as e:  # pragma: no cover - setup.sh installs it
        raise ImportError("writing .mkv/.mp4 needs PyAV: pip install av") from e
    return c


def quantize(frame, bit_depth: int = 8) -> np.ndarray:
    """``round(clip(v, 0, 1) * (2**bit_depth - 1))`` as uint8 / uint16, NaN -> 0."""
    a = np.asarray(frame, dtype=np.float32)
    top = float((1 << bit_depth) - 1)
    q = np.rint(np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0) * np.float32(top))
    return q.astype(np.uint8 if bit_depth == 8 else np.uint16)


def _fps_rational(fps):
    from fractions import Fraction
    return Fraction(float(fps)).limit_denominator(1001)


class VideoWriter:
    """Write float frames to a .mkv / .mp4 file.

    The file is written under a temporary name in the target folder and renamed
    onto ``path`` by :meth:`close` (also after an interruption: the container is
    finalised with the frames written so far and is playable). :meth:`abort`
    (used on errors) removes the temporary file and leaves ``path`` as it was.

    Parameters
    ----------
    path : str or os.PathLike
        ``.mkv`` or ``.mp4``.
    height, width : int
        Frame size, 1..16384 (``h264``: at least 2 x 2).
    channels : int
        1, 3 or 4.
    fps : float
        Frame rate stored in the container, in (0, 1000].
    codec : {"ffv1", "h264"}, optional
        Default by extension: ffv1 for .mkv, h264 for .mp4.
    crf : int, optional
        h264 quality 0..51 (default 18); 0 = lossless 8-bit RGB (libx264rgb).
    bit_depth : {8, 16}
        Integer depth of the stored frames (16 only for ffv1).
    metadata : mapping of str to str, optional
        Container tags (e.g. ``title``, ``comment``).
    threads : int, optional
        Encoder threads (default: the number of CPUs).
    """

    def __init__(self, path, height: int, width: int, channels: int = 3, fps: float = 25.0,
                 codec: Optional[str] = None, crf: Optional[int] = None, bit_depth: int = 8,
                 metadata: Optional[Mapping[str, str]] = None, threads: Optional[int] = None):
        self.codec = check_container_args(path, codec, crf, bit_depth, fps)
        if channels not in (1, 3, 4):
            raise ValueError(f"channels = {channels}: must be 1, 3 or 4")
        lo = 2 if self.codec == "h264" else 1
        if not (lo <= height <= 16384 and lo <= width <= 16384):
            raise ValueError(f"frame {height}x{width}: height and width must be in {lo}..16384 for {self.codec}")
        import av

        self.path = os.fspath(path)
        self.height, self.width, self.channels, self.bit_depth = int(height), int(width), int(channels), bit_depth
        self.crf = 18 if (self.codec == "h264" and crf is None) else crf
        self.frames = 0
        self._closed = False
        ext = os.path.splitext(self.path)[1].lower()
        self._tmp = make_temporary(self.path)
        try:
            self._out = av.open(self._tmp, mode="w", format="matroska" if ext == ".mkv" else "mp4")
            for k, v in (metadata or {}).items():
                self._out.metadata[str(k)] = str(v)
            nthreads = int(threads) if threads else (os.cpu_count() or 1)
            if self.codec == "ffv1":
                # level 3 allows slices, which FFV1 encodes in parallel; slicecrc
                # lets a decoder detect a damaged slice.
                slices = 4 if min(height, width) >= 64 else 1
                st = self._out.add_stream("ffv1", rate=_fps_rational(fps),
                                          options={"level": "3", "slices": str(slices), "slicecrc": "1",
                                                   "g": "1"})
                st.pix_fmt = {1: {8: "gray", 16: "gray16le"}, 3: {8: "bgr0", 16: "rgb48le"},
                              4: {8: "bgra", 16: "rgba64le"}}[self.channels][bit_depth]
                self._in_fmt = {1: {8: "gray", 16: "gray16le"}, 3: {8: "rgb24", 16: "rgb48le"},
                                4: {8: "rgba", 16: "rgba64le"}}[self.channels][bit_depth]
            elif self.crf == 0:
                st = self._out.add_stream("libx264rgb", rate=_fps_rational(fps),
                                          options={"crf": "0", "preset": "veryfast"})
                st.pix_fmt = "rgb24"
                self._in_fmt = "rgb24"
            else:
                st = self._out.add_stream("libx264", rate=_fps_rational(fps),
                                          options={"crf": str(self.crf), "preset": "veryfast"})
                st.pix_fmt = "yuv420p" if (height % 2 == 0 and width % 2 == 0) else "yuv444p"
                # Tag what swscale's default conversion produces (BT.601 limited range),
                # so that players convert back with the same matrix.
                cc = st.codec_context
                cc.color_range, cc.colorspace, cc.color_primaries, cc.color_trc = 1, 6, 6, 6
                self._in_fmt = "rgb24"
            st.height, st.width = self.height, self.width
            st.codec_context.thread_count = nthreads
            st.codec_context.thread_type = "AUTO"
            self._stream = st
        except BaseException:
            self._cleanup()
            raise

    def write(self, frame) -> None:
        """Encode one float frame (H, W[, C]) of the writer's size and channels."""
        if self._closed:
            raise ValueError("write on a closed VideoWriter")
        import av
        a = np.asarray(frame)
        if a.ndim == 2:
            a = a[:, :, None]
        if a.shape != (self.height, self.width, self.channels):
            raise ValueError(f"frame shape {a.shape}: must be {(self.height, self.width, self.channels)}")
        q = quantize(a, self.bit_depth)
        if self._in_fmt == "rgb24":
            q = np.repeat(q, 3, axis=2) if self.channels == 1 else q[:, :, :3]
        elif self.channels == 1:
            q = q[:, :, 0]
        vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(q), format=self._in_fmt)
        if self.codec == "h264" and self.crf != 0:
            vf = vf.reformat(format=self._stream.pix_fmt)  # swscale's default: BT.601, limited range
        vf.pts = self.frames
        for pkt in self._stream.encode(vf):
            self._out.mux(pkt)
        self.frames += 1

    def close(self, metadata: Optional[Mapping[str, str]] = None) -> str:
        """Flush the encoder, write the container's index and rename onto ``path``.
        ``metadata``: tags that replace the constructor's (e.g. the frame count of
        a run cut short); the finished stream is then copied, packet by packet
        without re-encoding, into a file carrying them, since the container
        header holding the tags has already been written."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            for pkt in self._stream.encode(None):
                self._out.mux(pkt)
            self._out.close()
            if metadata is not None:
                self._retag(metadata)
            commit(self._tmp, self.path, fsync=True)
        except BaseException:
            self._cleanup()
            raise
        return self.path

    def _retag(self, metadata):
        """Replace the temporary file by a stream copy of it with the tags ``metadata``."""
        import av
        ext = os.path.splitext(self.path)[1].lower()
        tmp2 = make_temporary(self.path)
        try:
            with av.open(self._tmp) as src, av.open(tmp2, mode="w", format="matroska" if ext == ".mkv" else "mp4") \
                    as dst:
                for k, v in metadata.items():
                    dst.metadata[str(k)] = str(v)
                ist = src.streams.video[0]
                ost = dst.add_stream_from_template(ist)
                for pkt in src.demux(ist):
                    if pkt.dts is None:  # the demuxer's final empty packet
                        continue
                    pkt.stream = ost
                    dst.mux(pkt)
            os.replace(tmp2, self._tmp)
        except BaseException:
            discard(tmp2)
            raise

    def abort(self) -> None:
        """Drop the file: the temporary file is removed, ``path`` is left as it was."""
        if not self._closed:
            self._closed = True
            self._cleanup()

    def _cleanup(self):
        out = getattr(self, "_out", None)
        if out is not None:
            try:
                out.close()
            except Exception:
                pass
        discard(self._tmp)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None or issubclass(exc_type, KeyboardInterrupt):
            self.close()
        else:
            self.abort()
        return False


def scene_metadata(params, **extra) -> dict:
    """Container tags for a scene: ``title`` and a JSON ``comment`` with the
    scene parameters (SI units) and the run's settings (seed, method, ...)."""
    d = {"params": params.as_dict() if hasattr(params, "as_dict") else dict(params)}
    d.update(extra)
    return {"title": "turb: turbulence-distorted frames", "comment": json.dumps(d, sort_keys=True),
            "encoder_settings": ", ".join(f"{k}={v}" for k, v in sorted(extra.items()))}


def write_container(frames_iter, path, height: int, width: int, channels: int, fps: float = 25.0,
                    codec: Optional[str] = None, crf: Optional[int] = None, bit_depth: int = 8,
                    metadata: Optional[Mapping[str, str]] = None, on_frame=None, metadata_for=None) -> int:
    """Encode the frames of ``frames_iter`` (pairs ``(index, float frame)``) into ``path``.

    Encoding runs in one writer thread (frames must go in order) while the
    caller's iterator computes the next frame; at most two frames wait.
    On KeyboardInterrupt (SIGINT, or SIGTERM turned into one by ``turb video``)
    the frames already handed to the encoder are finished, the container is
    finalised and renamed onto ``path`` -- a playable file -- and the
    KeyboardInterrupt propagates, with the frames the file holds in its attribute
    ``frames_written``; ``metadata_for(n)``, if given, gives the tags of a file of
    ``n`` frames, written into the file cut short (so that a frame count in the
    tags is the true one). On any other error the file is dropped.
    Returns the number of frames written.
    """
    from concurrent.futures import ThreadPoolExecutor

    w = VideoWriter(path, height, width, channels, fps=fps, codec=codec, crf=crf, bit_depth=bit_depth,
                    metadata=metadata)
    pending = []
    pool = ThreadPoolExecutor(max_workers=1)
    try:
        try:
            for _, frame in frames_iter:
                pending.append(pool.submit(w.write, frame))
                while len(pending) > 2 or (pending and pending[0].done()):
                    pending.pop(0).result()
                    if on_frame:
                        on_frame()
            while pending:
                pending.pop(0).result()
                if on_frame:
                    on_frame()
        except KeyboardInterrupt as e:
            # Frames already queued are encoded (a few hundred ms at most); the
            # file then holds every frame whose computation had finished.
            for f in pending:
                f.result()
            pool.shutdown(wait=True)
            w.close(metadata=None if metadata_for is None else metadata_for(w.frames))
            e.frames_written = w.frames
            raise
        pool.shutdown(wait=True)
        w.close()
    except KeyboardInterrupt:
        raise
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        w.abort()
        raise
    return w.frames
