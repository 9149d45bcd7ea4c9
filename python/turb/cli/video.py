"""``turb video``: stream distorted frames to a folder of EXR/PNG files or to one .mkv/.mp4."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys

from ._common import (Progress, add_camera_args, add_flow_args, add_scene_args, camera_options, check_frames,
                      check_out_dir, flow_options, load_input_channels, scene_params)

#: EXR compression of `turb video` frames, chosen by measurement (bench/bench_video.py --disk,
#: README "Writing video"): uncompressed float32 is the only lossless float output that kept up
#: with the in-memory rate at 1024^2 (0.93x; zip 0.35x, zips 0.46x, piz 0.49x, half zip 0.44x,
#: PNG 0.48x on the 2-core test machine), at 12 MiB per frame (zip: 2.4 MiB).
VIDEO_EXR_COMPRESSION = "none"
#: frame files encoded at once by `turb video`
VIDEO_WRITERS = 2
#: zlib level of `turb video` PNG frames: level 1 encoded a 1024^2 RGB fig10 frame in 52 ms
#: against 139 ms at Pillow's default 6, and the file was smaller (0.93 against 1.20 MiB);
#: the pixels are the same (bench/bench_video.py --disk, 2-core Xeon)
VIDEO_PNG_LEVEL = 1


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb video`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("video", help="stream N independent distorted frames to a folder")
    p.add_argument("input", help='image or "chart"')
    p.add_argument("-o", "--output", required=True,
                   help="output folder of frame files, or a video file ending in .mkv or .mp4")
    p.add_argument("--frames", type=int, required=True, help="number of frames (>= 1)")
    p.add_argument("--start", type=int, default=0,
                   help="first frame index (resume an interrupted run); start + frames - 1 <= 2**63-1")
    p.add_argument("--format", default="exr", choices=["exr", "png"])
    p.add_argument("--half", action="store_true", help="EXR: 16-bit half floats")
    p.add_argument("--compression", default=None, choices=["none", "zip", "zips", "piz", "rle"],
                   help=f"EXR compression (default {VIDEO_EXR_COMPRESSION}: uncompressed float32, the only "
                        "lossless float output measured to keep up with the in-memory rate; zip files are ~5x "
                        "smaller and ~3x slower to write)")
    p.add_argument("--writers", type=int, default=None,
                   help=f"frame files encoded at once (default {VIDEO_WRITERS})")
    g = p.add_argument_group("video file (-o clip.mkv | clip.mp4, through PyAV)")
    g.add_argument("--codec", default=None, choices=["ffv1", "h264"],
                   help="ffv1 (lossless, .mkv only; default for .mkv) or h264 (default for .mp4)")
    g.add_argument("--crf", type=int, default=None, help="h264 quality 0..51 (default 18; 0 = lossless RGB)")
    g.add_argument("--fps", type=float, default=25.0,
                   help="frame rate stored in the file (default 25); with --wind also the time between frames")
    g.add_argument("--bit-depth", type=int, default=8, choices=[8, 16],
                   help="integer depth of the stored frames (16: ffv1 only); values are clip(v, 0, 1) scaled")
    p.add_argument("--save-fields", action="store_true", help="also write field_NNNNNN.exr (dx, dy)")
    add_flow_args(p, fps=False, exposure=True)
    add_scene_args(p)
    add_camera_args(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Stream ``args.frames`` frames to ``args.output`` (SIGTERM stops it like Ctrl-C); returns the exit status."""
    from ..io.video import OTHER_VIDEO_EXT, is_container
    container = is_container(args.output)
    flow = flow_options(args)
    camera = camera_options(args)
    if os.path.splitext(args.output)[1].lower() in OTHER_VIDEO_EXT:
        raise ValueError(f"output {args.output!r}: video containers supported are .mkv and .mp4")
    if container:
        from ..io.video import check_container_args
        check_container_args(args.output, args.codec, args.crf, args.bit_depth, args.fps)
    elif args.codec is not None or args.crf is not None or args.bit_depth != 8:
        raise ValueError("--codec, --crf and --bit-depth are for .mkv/.mp4 outputs")
    check_frames(args.start, args.frames, "--start")  # before the input is read or a folder made
    img, names = load_input_channels(args.input)
    check_camera(camera, img, args.blur, "--wavelengths")
    p = scene_params(args)

    def on_term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    done = []
    try:
        sim, paths = run_video(img, p, args.output, args.frames, start=args.start, seed=args.seed,
                               method=args.method, warp=args.warp, fmt=args.format, half=args.half,
                               compression=args.compression, save_fields=args.save_fields, device=args.device,
                               tolerance=args.tolerance, fps=args.fps, codec=args.codec, crf=args.crf,
                               bit_depth=args.bit_depth, writers=args.writers, blur=args.blur, flow=flow,
                               channels=names, camera=camera, geometry=args.geometry)
        done = paths
    except KeyboardInterrupt as e:
        if container:
            n = getattr(e, "frames_written", None)  # set only once the file is finalised
            if n is None:
                print(f"\ninterrupted before the video was written; {args.output} was not written",
                      file=sys.stderr)
            else:
                print(f"\ninterrupted; {args.output} is finalised with the {n} frames computed so far",
                      file=sys.stderr)
            return 130
        existing = sorted(f for f in os.listdir(args.output) if f.startswith("frame_"))
        last = existing[-1] if existing else None
        print(f"\ninterrupted; complete files are in {args.output} (last: {last}); resume with --start",
              file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    print(f"wrote {args.frames} frames to {args.output}" if container else
          f"wrote {len(done)} frames to {args.output}")
    return 0


def run_video(img, params, out_dir, frames, start=0, seed=0, method="exact", warp="scatter", fmt="exr",
              half=False, compression=None, save_fields=False, device=None, progress=True, sim=None,
              tolerance=1e-3, fps=25.0, codec=None, crf=None, bit_depth=8, writers=None, blur="auto",
              flow=None, channels=None, camera=None, geometry="spherical"):
    """Stream frames start..start+frames-1 to out_dir/frame_NNNNNN.<fmt>; returns (sim, paths).

    Each file is complete or absent (temporary name, then rename); an interrupted run
    resumes with ``start``. ``sim`` reuses an existing Simulator (then params, seed,
    method and device are its own). ``compression`` None is the EXR default
    (VIDEO_EXR_COMPRESSION). ``writers``: frame files encoded at once (default
    VIDEO_WRITERS). When out_dir ends in .mkv or .mp4 the frames go into one video
    container instead (turb.io.video: fps, codec, crf, bit_depth) and paths is [out_dir].
    ``flow`` (turb.cli.flow.flow_settings: wind, fps, layers, boiling) makes the frames
    temporally correlated (frozen flow, at ``flow["fps"]``, which is then also the
    container's rate); its settings go into the container's tags, or for a folder into
    turb_video.json next to the frames, which a resume (``start`` > 0) must match.
    ``channels``: the names of img's channels (default Y, RGB or RGBA by their count);
    EXR frames keep any names, PNG frames and containers hold Y, RGB or RGBA only
    (ValueError before any work otherwise). ``camera``: the Simulator keywords ``sensor``
    (turb.Sensor or dict) and ``wavelengths`` (one per channel) of turb.cli._common.camera_options,
    recorded in the sidecar or the container's tags.
    """
    if flow is not None:
        fps = flow["fps"]
    from ..io.images import check_output_channels, default_channels
    from ..io.video import is_container
    c = img.shape[2] if img.ndim == 3 else 1
    channels = default_channels(c) if channels is None else list(channels)
    if channels is None:
        raise ValueError(f"img has {c} channels: give their names (channels=...) for a {c}-channel video")
    if len(channels) != c:
        raise ValueError(f"channels: {len(channels)} names for {c} channels")
    check_output_channels(out_dir if is_container(out_dir) else os.path.join(out_dir, f"frame_NNNNNN.{fmt}"),
                          channels)
    camera = dict(camera or {})
    check_camera(camera, img, blur, "wavelengths")
    if is_container(out_dir):
        return _run_video_container(img, params, out_dir, frames, start, seed, method, warp, device, progress,
                                    sim, tolerance, fps, codec, crf, bit_depth, blur, flow, camera, geometry)
    if compression is None:
        compression = VIDEO_EXR_COMPRESSION
    nw = VIDEO_WRITERS if writers is None else writers
    if not isinstance(nw, int) or isinstance(nw, bool) or not 1 <= nw <= 64:
        raise ValueError(f"writers = {writers!r}: must be an integer in 1..64")
    from ..simulator import Simulator
    if frames < 1:
        raise ValueError(f"frames = {frames}: must be >= 1")
    if start < 0:
        raise ValueError(f"start = {start}: must be >= 0")
    if fmt not in ("exr", "png"):
        raise ValueError(f"format = {fmt!r}: must be exr or png")
    # the settings that fix the frames go into the folder's sidecar; a later run into
    # the folder (a resume or not) must match them, checked before anything is written
    from .. import __version__
    from .sidecar import FolderLock, check_sidecar, sidecar_settings, write_sidecar
    side = sidecar_settings(params if sim is None else sim.params, seed if sim is None else sim.seed, method,
                            tolerance, warp, blur, fmt, half, compression, img.shape[:2], flow, channels,
                            geometry=geometry if sim is None else sim.geometry, **camera_record(camera))
    if os.path.isdir(out_dir):
        check_sidecar(out_dir, side, start)
    check_out_dir(out_dir)
    lock = FolderLock(out_dir)
    try:
        old = check_sidecar(out_dir, side, start)  # again under the lock: another run may have just written it
        _remove_stale_temporaries(out_dir)
        if sim is None:
            from .flow import simulator_kwargs
            sim = Simulator(params, img.shape[:2], method=method, seed=seed, device=device, tolerance=tolerance,
                            blur=blur, geometry=geometry, **simulator_kwargs(flow), **camera)
        write_sidecar(out_dir, side, sim, start, frames, old, __version__)
        return _write_frames(sim, img, out_dir, frames, start, warp, fmt, half, compression, save_fields,
                             progress, nw, channels)
    finally:
        lock.close()


def check_camera(camera, img, blur, flag):
    """Before any work: the wavelengths are valid, one per channel of ``img``, and not with
    the random blur (one wavelength only); ValueError naming ``flag``."""
    w = (camera or {}).get("wavelengths")
    if w is None:
        return
    from ..simulator import _wavelengths
    try:
        w = _wavelengths(w)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{flag}: {e}") from None
    c = img.shape[2] if img.ndim == 3 else 1
    if len(w) != c:
        raise ValueError(f"{flag}: {len(w)} wavelengths for an image of {c} channel(s): give one per channel")
    if blur == "random":
        raise ValueError(f'{flag}: not with --blur random (the random blur renders one wavelength)')


def camera_record(camera):
    """The sensor (its turb.Sensor fields) and wavelengths [m] of ``camera`` for the sidecar
    and container tags; only those given (a run without them records what it always did)."""
    import dataclasses
    out = {}
    camera = camera or {}
    if camera.get("sensor") is not None:
        from ..sensor import Sensor
        out["sensor"] = dataclasses.asdict(Sensor.from_any(camera["sensor"]))
    if camera.get("wavelengths") is not None:
        out["wavelengths"] = [float(x) for x in camera["wavelengths"]]
    return out


def _remove_stale_temporaries(out_dir):
    """Remove the temporary files of frames and fields that a killed run left in
    ``out_dir`` (``.frame_NNNNNN.exr.<id>.tmp`` of turb.io.atomic, ``.frame_NNNNNN.exr.turbtmp.<id>``
    of the C EXR writer). Called under the folder's lock: no other run is writing them."""
    from ..io.atomic import is_temporary
    for name in os.listdir(out_dir):
        if name.startswith((".frame_", ".field_")) and (is_temporary(name) or ".turbtmp." in name):
            try:
                os.unlink(os.path.join(out_dir, name))
            except FileNotFoundError:
                pass


def _write_frames(sim, img, out_dir, frames, start, warp, fmt, half, compression, save_fields, progress, nw,
                  channels):
    """The frame loop of run_video (the folder locked, its sidecar written)."""
    from ..io.exr import write_exr
    from ..io.images import write_image
    bar = Progress(frames) if progress else None
    paths = []

    def write(i, frame):
        path = os.path.join(out_dir, f"frame_{i:06d}.{fmt}")
        if fmt == "exr":
            write_image(path, frame, half=half, compression=compression, channels=channels)
        else:
            write_image(path, frame, png_level=VIDEO_PNG_LEVEL)
        if save_fields:
            write_exr(os.path.join(out_dir, f"field_{i:06d}.exr"), sim.field(i), channels=("dx", "dy"))
        return path

    # Encoding a file (zlib for EXR/PNG) takes about as long as computing a frame:
    # writer threads (the C writer and Pillow's encoder release the GIL) overlap it
    # with the device work of the next frames. At most `nw` frames wait, so memory
    # stays bounded.
    from concurrent.futures import ThreadPoolExecutor
    pending = []
    try:
        with ThreadPoolExecutor(max_workers=nw) as pool:
            for i, frame in sim.frames(img, frames, start=start, method=warp):
                pending.append(pool.submit(write, i, frame))
                while len(pending) > nw or (pending and pending[0].done()):
                    paths.append(pending.pop(0).result())
                    if bar:
                        bar.step()
            while pending:
                paths.append(pending.pop(0).result())
                if bar:
                    bar.step()
    finally:
        if bar:
            bar.close()
    return sim, paths


def _run_video_container(img, params, path, frames, start, seed, method, warp, device, progress, sim,
                         tolerance, fps, codec, crf, bit_depth, blur="auto", flow=None, camera=None,
                         geometry="spherical"):
    """run_video into one .mkv/.mp4 (turb.io.video.write_container)."""
    from .. import __version__
    from ..io.video import check_container_args, scene_metadata, write_container
    from ..simulator import Simulator
    if frames < 1:
        raise ValueError(f"frames = {frames}: must be >= 1")
    if start < 0:
        raise ValueError(f"start = {start}: must be >= 0")
    check_container_args(path, codec, crf, bit_depth, fps)
    if os.path.isdir(path):
        raise ValueError(f"output {path!r} is a folder: a .mkv/.mp4 output must name a file")
    check_out_dir(os.path.dirname(os.path.abspath(path)))
    if sim is None:
        from .flow import simulator_kwargs
        sim = Simulator(params, img.shape[:2], method=method, seed=seed, device=device, tolerance=tolerance,
                        blur=blur, geometry=geometry, **simulator_kwargs(flow), **camera)
    h, w = img.shape[:2]
    c = img.shape[2] if img.ndim == 3 else 1
    extra = {}
    if flow is not None:
        from .flow import flow_metadata
        fm = flow_metadata(sim)
        extra = {"wind": fm["wind"], "boiling": fm["boiling"], "n_layers": fm["n_layers"],
                 **({"exposure_s": fm["exposure"]} if fm.get("exposure") else {}),
                 "layer_shifts_px_per_frame": [[round(c, 6) for c in L["shift_px_per_frame"]] for L in fm["layers"]]}
    camera = camera or {}
    extra.update(camera_record(camera))
    extra["geometry"] = getattr(sim, "geometry", geometry)

    def metadata_for(n):
        """The container's tags for a file of n frames (a run cut short holds fewer)."""
        meta = scene_metadata(sim.params, seed=getattr(sim, "_seed", seed), method=method,
                              tolerance=tolerance, warp=warp, fps=fps, first_frame=start, frames=n,
                              size=f"{w}x{h}", turb_version=__version__, **extra)
        if flow is not None:
            meta["frozen_flow"] = json.dumps(fm, sort_keys=True)
        return meta

    meta = metadata_for(frames)
    bar = Progress(frames) if progress else None
    try:
        write_container(sim.frames(img, frames, start=start, method=warp), path, h, w, c, fps=fps, codec=codec,
                        crf=crf, bit_depth=bit_depth, metadata=meta, on_frame=bar.step if bar else None,
                        metadata_for=metadata_for)
    finally:
        if bar:
            bar.close()
    return sim, [path]
