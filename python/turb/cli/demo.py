"""``turb demo``: the built-in example, the test chart through the fig10 preset."""

from __future__ import annotations

import argparse
import json
import os

from ._common import add_scene_args, check_out_dir, scene_params
from .info import run as run_info
from .plot_correlation import plot_correlation
from .video import run_video

#: the demo's correlated clip: wind (m/s, x right), frame rate and length (0.9..4.8 px/frame for fig10)
DEMO_WIND, DEMO_FPS, DEMO_WIND_FRAMES = (0.15, 0.0), 25.0, 36
#: the clip's exposure time [s]: 10 ms, a camera's usual daylight exposure at 25 fps (docs/exposure.md)
DEMO_EXPOSURE = 0.01
#: the random-blur clip's crop of the chart (px): the short-exposure PSF of every pixel
#: changes from frame to frame and drifts with the layers (docs/blur.md, "The breathing field")
DEMO_RANDOM_CROP = 192


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``turb demo`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser("demo", help="the built-in example: test chart, fig10, frames + before/after + preview")
    p.add_argument("-o", "--output", default="demo-out", help="output folder")
    p.add_argument("--frames", type=int, default=50)
    p.add_argument("--format", default="exr", choices=["exr", "png"], help="frame files (default exr)")
    add_scene_args(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """The built-in example: the test chart through the fig10 preset, frames, a before/after
    image, GIF and MP4 previews (one with random blur) and the Fig. 4 plot in ``args.output``; returns the exit status."""
    import numpy as np

    from ..chart import test_chart
    from ..io.images import write_gif, write_image
    out = args.output
    check_out_dir(out)
    args.json = False
    run_info(args)
    img = test_chart(512, 512)
    p = scene_params(args)
    frames_dir = os.path.join(out, "frames")
    sim, paths = run_video(img, p, frames_dir, args.frames, seed=args.seed, fmt=args.format, compression="zip",
                           blur=args.blur, tolerance=args.tolerance, geometry=args.geometry)
    print(f"wrote {len(paths)} frames to {frames_dir}/ (sigma = {sim.sigma_px:.2f} px, "
          f"f theta_D = {p.f_theta_d_px:.2f} px, realised covariance error {sim.covariance_error:.3g}, "
          f"blur {sim.blur})")
    first = sim.render(img, 0)
    side = np.concatenate([img, np.ones((img.shape[0], 8, 3), np.float32), first], axis=1)
    print("wrote", write_image(os.path.join(out, "before_after.png"), side))
    preview = [sim.render(img, i) for i in range(min(args.frames, 24))]
    print("wrote", write_gif(os.path.join(out, "preview.gif"), preview))
    # frozen flow (docs/frozen_flow.md): the same scene with a light crosswind, frames correlated in time
    from ..simulator import Simulator
    from .flow import flow_metadata, layer_lines
    with Simulator(p, img.shape[:2], seed=args.seed, tolerance=args.tolerance, blur=args.blur, geometry=args.geometry, wind=DEMO_WIND,
                   frame_rate=DEMO_FPS, exposure=DEMO_EXPOSURE) as fsim:
        clip = [f for _, f in fsim.frames(img, DEMO_WIND_FRAMES)]
        fm = flow_metadata(fsim)
        # (no temporal_error here: at 512^2 it costs ~30 s; turb validate --wind reports it)
        print(f"frozen flow: wind {DEMO_WIND} m/s at {DEMO_FPS:g} fps, exposure {1e3 * DEMO_EXPOSURE:g} ms "
              f"({fsim.exposure_subframes} sub-frames), {DEMO_WIND_FRAMES} frames:")
        for line in layer_lines(fsim.layers):
            print(line)
    print("wrote", write_gif(os.path.join(out, "preview_wind.gif"), clip, fps=DEMO_FPS))
    # random short-exposure blur under the same wind: a crop, so that the PSFs are visible
    c0 = (img.shape[0] - DEMO_RANDOM_CROP) // 2
    crop = np.ascontiguousarray(img[c0:c0 + DEMO_RANDOM_CROP, c0:c0 + DEMO_RANDOM_CROP])
    with Simulator(p, crop.shape[:2], seed=args.seed, tolerance=args.tolerance, blur="random", geometry=args.geometry,
                   wind=DEMO_WIND, frame_rate=DEMO_FPS, exposure=DEMO_EXPOSURE) as rsim:
        rclip = [f for _, f in rsim.frames(crop, DEMO_WIND_FRAMES)]
        print(f"random blur: {rsim.blur_info['model']} model, {DEMO_RANDOM_CROP}^2 crop, {DEMO_WIND_FRAMES} frames")
    print("wrote", write_gif(os.path.join(out, "preview_random_blur.gif"), rclip, fps=DEMO_FPS))
    try:
        from .. import __version__
        from ..io.video import scene_metadata, write_container
        meta = scene_metadata(p, seed=args.seed, fps=DEMO_FPS, frames=len(clip), wind=fm["wind"],
                              exposure_s=DEMO_EXPOSURE,
                              n_layers=fm["n_layers"], turb_version=__version__)
        meta["frozen_flow"] = json.dumps(fm, sort_keys=True)
        mp4 = os.path.join(out, "preview_wind.mp4")
        write_container(enumerate(clip), mp4, img.shape[0], img.shape[1], img.shape[2], fps=DEMO_FPS, metadata=meta)
        print("wrote", mp4)
    except ImportError:
        print("(preview_wind.mp4 skipped: writing .mp4 needs PyAV, pip install av)")
    print("wrote", plot_correlation(os.path.join(out, "fig4_correlation.png")))
    return 0
