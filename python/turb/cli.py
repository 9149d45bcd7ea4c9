"""The ``turb`` command line: render, video, dataset, validate, info, devices, demo."""

import argparse
import json
import os
import signal
import sys
import time

from . import _errors

_PHYS = [  # (option, Params name, help)
    ("--cn2", "cn2", "Cn^2 [m^-2/3]"),
    ("--distance", "distance", "path length L [m]"),
    ("--focal-length", "focal_length", "focal length f [m]"),
    ("--f-number", "f_number", "f-number N (aperture D = f/N)"),
    ("--aperture", "aperture", "aperture diameter D [m]"),
    ("--wavelength", "wavelength", "wavelength [m]"),
    ("--pixel-pitch", "pixel_pitch", "pixel pitch [m]"),
    ("--height", "height", "height above ground h [m] (L0 = 0.4 h)"),
    ("--outer-scale", "outer_scale", "outer scale L0 [m]"),
]


def _add_scene_args(p):
    g = p.add_argument_group("scene (SI units; start from --preset, override any value)")
    g.add_argument("--preset", default="fig10", help="fig10 (paper Sec. 4.3, default), fig11, fig12 (Table 1)")
    for opt, _, h in _PHYS:
        g.add_argument(opt, type=float, default=None, help=h)
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--method", default="exact", choices=["exact", "paper", "single_grid"],
                   help="field synthesis method (default exact: two-scale, error within --tolerance)")
    p.add_argument("--tolerance", type=float, default=1e-3,
                   help="largest covariance error accepted, in units of sigma^2 (default 1e-3; picks the grids)")
    p.add_argument("--warp", default="scatter", choices=["scatter", "gather"], help="warp method")
    p.add_argument("--blur", default="auto", choices=["auto", "none", "mean", "random"],
                   help="short-exposure blur after the warp (default auto: the planner decides, see turb info; "
                        "none = tilt only, the paper's frames; random = per-frame random, spatially varying PSFs)")
    p.add_argument("--device", default=None, help='OpenCL device: "P:D" or a name substring')


def _add_flow_args(p, fps=True):
    """--wind/--wind-profile/--layers/--boiling (frozen flow, issue 12; turb/flow_cli.py)."""
    g = p.add_argument_group("frozen flow (temporally correlated frames; without --wind frames are independent)")
    w = g.add_mutually_exclusive_group()
    w.add_argument("--wind", default=None, metavar="VX,VY",
                   help="crosswind in m/s in the scene plane (x to the image's right, y down), e.g. 0.2,0")
    w.add_argument("--wind-profile", default=None, metavar="FILE.csv",
                   help="the wind along the path: CSV rows xi,vx,vy (xi = distance from the camera / L in [0, 1], "
                        "increasing; m/s), linearly interpolated")
    g.add_argument("--layers", type=int, default=None, help="layers moved separately, 1..16 (default 4)")
    g.add_argument("--boiling", type=float, default=None,
                   help="eddy decorrelation rate in 1/s, >= 0 (default 0: pure frozen flow)")
    if fps:
        g.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")


def _params(args):
    from .params import preset
    p = preset(args.preset)
    changes = {name: getattr(args, name) for _, name, _ in _PHYS if getattr(args, name) is not None}
    return p.replace(**changes) if changes else p


def cmd_info(args):
    flow = _flow(args)
    p = _params(args)
    rows = [
        ("Fresnel number q (Eq. 2)", p.fresnel_number, ""),
        ("gamma(q) (Eq. 3, corrected)", p.gamma, ""),
        ("sigma_AA (Eq. 1)", p.sigma_aa, "rad"),
        ("sigma (pixels)", p.sigma_px, "px"),
        ("theta_D = D/L (Eq. 9)", p.theta_d, "rad"),
        ("f theta_D", p.f_theta_d_px, "px"),
        ("rho = L0/D (Eq. 11)", p.rho, ""),
        ("aperture D", p.aperture_m, "m"),
        ("outer scale L0", p.outer_scale_m, "m"),
    ]
    from . import _turb
    from .simulator import BLURS
    blur = getattr(args, "blur", "auto")
    d = dict(p._inputs)
    d["cn2_profile"] = None if p.cn2_profile is None else p.cn2_profile.tolist()
    bc = _turb.blur_choice(d, float(getattr(args, "tolerance", 1e-3)), BLURS[blur])
    choice = {v: k for k, v in BLURS.items()}[bc["blur"]]
    dev = bc["max_deviation"]
    if args.json:
        d = p.as_dict()
        d.update(p._optics)
        d["blur"] = choice
        d["blur_max_deviation"] = dev
        if flow is not None:
            from .layers import layers
            d["flow"] = {"wind": flow["wind"].tolist(), "fps": flow["fps"], "boiling": flow["boiling"],
                         "layers": layers(p, flow["layers"] or 4, flow["wind"], flow["fps"])}
        print(json.dumps(d, indent=2))
        return 0
    rows += [
        ("r0 (spherical wave)", p.r0, "m"),
        ("D/r0", p.d_over_r0, ""),
        ("lambda/r0", p.lambda_over_r0_px, "px"),
        ("theta0 (isoplanatic angle)", p.isoplanatic_angle, "rad"),
        ("theta0", p.isoplanatic_angle_px, "px"),
        ("Fried Z-tilt sigma (alpha=1)", p.sigma_fried_px, "px"),
        ("diffraction cut-off", p.cutoff, "cycles/px"),
        ("max |1 - short-exposure MTF|", dev, ""),
    ]
    print(f"scene: {p!r}")
    for name, value, unit in rows:
        print(f"  {name:<30} {value:.6g} {unit}")
    print(f"  {'blur (--blur ' + blur + ')':<30} {choice}")
    if flow is not None:
        from .flow_cli import layer_lines
        from .layers import layers
        rows = layers(p, flow["layers"] or 4, flow["wind"], flow["fps"])
        print(f"  frozen flow at {flow['fps']:g} fps, boiling {flow['boiling']:g} 1/s "
              f"(screen lives: see the Simulator's layers):")
        for line in layer_lines(rows):
            print("  " + line)
    return 0


def _flow(args):
    """The checked frozen-flow options of ``args`` (turb.flow_cli.flow_settings), None without wind."""
    from .flow_cli import flow_settings
    return flow_settings(args)


def plot_correlation(path, rhos=(4, 10), eta_max=60.0):
    """The paper's Fig. 4: b∥ and b⊥ against η for the given ρ, written to a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .physics import correlation_table

    eta = np.linspace(0, eta_max, 601)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for rho, color in zip(rhos, ("C0", "C1", "C2", "C3")):
        bp, bq = correlation_table(rho, eta_max).eval(eta)
        ax.plot(eta, bp, color=color, label=f"b∥, ρ = {rho:g}")
        ax.plot(eta, bq, color=color, ls="--", label=f"b⊥, ρ = {rho:g}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("η = θ / θ_D")
    ax.set_ylabel("correlation")
    ax.set_title("Eq. (15): AA correlation functions (paper Fig. 4)")
    ax.legend()
    fig.tight_layout()
    _save_fig(fig, path)
    return path


def _save_fig(fig, path):
    import matplotlib.pyplot as plt
    tmp = path + ".tmp.png"
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def cmd_plot_correlation(args):
    print(plot_correlation(args.output, [float(r) for r in args.rho.split(",")], args.eta_max))
    return 0


def cmd_devices(args):
    from .device import devices
    for line in devices():
        print(line)
    return 0


def _load_input(path):
    from .chart import test_chart
    from .imageio import read_image
    if path == "chart":
        return test_chart(512, 512)
    return read_image(path)


def _check_out_dir(d):
    """Create the output folder if needed and prove it writable (a probe file, so a
    read-only file system or a full quota is caught before any frame is computed)."""
    import tempfile
    try:
        os.makedirs(d, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".turb-probe-", dir=d)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OSError(e.errno, f"output folder {d!r} cannot be created or written: {e.strerror}") from None


def cmd_render(args):
    from .imageio import write_image
    from .simulator import Simulator
    from .exr import write_exr
    _check_frames(args.index)
    img = _load_input(args.input)
    p = _params(args)
    d = os.path.dirname(os.path.abspath(args.output))
    _check_out_dir(d)
    sim = Simulator(p, img.shape[:2], method=args.method, seed=args.seed, device=args.device,
                    tolerance=args.tolerance, blur=args.blur)
    out = sim.render(img, args.index, method=args.warp)
    write_image(args.output, out)
    if args.save_field:
        write_exr(args.save_field, sim.field(args.index), channels=("dx", "dy"))
    print(f"wrote {args.output} ({img.shape[1]}x{img.shape[0]}, sigma = {sim.sigma_px:.3f} px, "
          f"covariance error {sim.covariance_error:.3g}, blur {sim.blur})")
    return 0


class _Progress:
    def __init__(self, total, stream=sys.stderr):
        self.total, self.stream, self.t0, self.done = total, stream, time.perf_counter(), 0

    def step(self):
        self.done += 1
        el = time.perf_counter() - self.t0
        fps = self.done / el if el > 0 else 0.0
        n = int(30 * self.done / self.total)
        self.stream.write(f"\r[{'#' * n}{'.' * (30 - n)}] {self.done}/{self.total} frames, {fps:.1f} frames/s")
        self.stream.flush()

    def close(self):
        self.stream.write("\n")


def run_video(img, params, out_dir, frames, start=0, seed=0, method="exact", warp="scatter", fmt="exr",
              half=False, compression=None, save_fields=False, device=None, progress=True, sim=None,
              tolerance=1e-3, fps=25.0, codec=None, crf=None, bit_depth=8, writers=None, blur="auto",
              flow=None):
    """Stream frames start..start+frames-1 to out_dir/frame_NNNNNN.<fmt>; returns (sim, paths).

    Each file is complete or absent (temporary name, then rename); an interrupted run
    resumes with ``start``. ``sim`` reuses an existing Simulator (then params, seed,
    method and device are its own). ``compression`` None is the EXR default
    (VIDEO_EXR_COMPRESSION). ``writers``: frame files encoded at once (default
    VIDEO_WRITERS). When out_dir ends in .mkv or .mp4 the frames go into one video
    container instead (turb.videoio: fps, codec, crf, bit_depth) and paths is [out_dir].
    ``flow`` (turb.flow_cli.flow_settings: wind, fps, layers, boiling) makes the frames
    temporally correlated (frozen flow, at ``flow["fps"]``, which is then also the
    container's rate); its settings go into the container's tags, or for a folder into
    turb_video.json next to the frames, which a resume (``start`` > 0) must match.
    """
    if flow is not None:
        fps = flow["fps"]
    from .videoio import is_container
    if is_container(out_dir):
        return _run_video_container(img, params, out_dir, frames, start, seed, method, warp, device, progress,
                                    sim, tolerance, fps, codec, crf, bit_depth, blur, flow)
    if compression is None:
        compression = VIDEO_EXR_COMPRESSION
    nw = VIDEO_WRITERS if writers is None else writers
    if not isinstance(nw, int) or isinstance(nw, bool) or not 1 <= nw <= 64:
        raise ValueError(f"writers = {writers!r}: must be an integer in 1..64")
    from .exr import write_exr
    from .imageio import write_image
    from .simulator import Simulator
    if frames < 1:
        raise ValueError(f"frames = {frames}: must be >= 1")
    if start < 0:
        raise ValueError(f"start = {start}: must be >= 0")
    if fmt not in ("exr", "png"):
        raise ValueError(f"format = {fmt!r}: must be exr or png")
    side = None
    if flow is None and start > 0:
        from .flow_cli import SIDECAR
        if os.path.exists(os.path.join(out_dir, SIDECAR)):
            raise ValueError(f"--start {start}: the frames in {out_dir} were made with frozen flow (see {SIDECAR}); "
                             f"resume with the same --wind/--wind-profile, --fps, --layers and --boiling")
    if flow is not None:
        from .flow_cli import check_sidecar, sidecar_settings
        side = sidecar_settings(params if sim is None else sim.params, seed if sim is None else sim.seed, method,
                                tolerance, warp, blur, fmt, half, compression, img.shape[:2], flow)
        old = check_sidecar(out_dir, side, start) if os.path.isdir(out_dir) else None
    _check_out_dir(out_dir)
    if sim is None:
        from .flow_cli import simulator_kwargs
        sim = Simulator(params, img.shape[:2], method=method, seed=seed, device=device, tolerance=tolerance,
                        blur=blur, **simulator_kwargs(flow))
    if side is not None:
        from . import __version__
        from .flow_cli import write_sidecar
        write_sidecar(out_dir, side, sim, start, frames, old, __version__)
    bar = _Progress(frames) if progress else None
    paths = []

    def write(i, frame):
        path = os.path.join(out_dir, f"frame_{i:06d}.{fmt}")
        if fmt == "exr":
            write_image(path, frame, half=half, compression=compression)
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


def _run_video_container(img, params, path, frames, start, seed, method, warp, device, progress, sim,
                         tolerance, fps, codec, crf, bit_depth, blur="auto", flow=None):
    """run_video into one .mkv/.mp4 (turb.videoio.write_container)."""
    from . import __version__
    from .simulator import Simulator
    from .videoio import check_container_args, scene_metadata, write_container
    if frames < 1:
        raise ValueError(f"frames = {frames}: must be >= 1")
    if start < 0:
        raise ValueError(f"start = {start}: must be >= 0")
    check_container_args(path, codec, crf, bit_depth, fps)
    if os.path.isdir(path):
        raise ValueError(f"output {path!r} is a folder: a .mkv/.mp4 output must name a file")
    _check_out_dir(os.path.dirname(os.path.abspath(path)))
    if sim is None:
        from .flow_cli import simulator_kwargs
        sim = Simulator(params, img.shape[:2], method=method, seed=seed, device=device, tolerance=tolerance,
                        blur=blur, **simulator_kwargs(flow))
    h, w = img.shape[:2]
    c = img.shape[2] if img.ndim == 3 else 1
    extra = {}
    if flow is not None:
        from .flow_cli import flow_metadata
        fm = flow_metadata(sim)
        extra = {"wind": fm["wind"], "boiling": fm["boiling"], "n_layers": fm["n_layers"],
                 "layer_shifts_px_per_frame": [[round(c, 6) for c in L["shift_px_per_frame"]] for L in fm["layers"]]}
    meta = scene_metadata(sim.params, seed=getattr(sim, "_seed", seed), method=method,
                          tolerance=tolerance, warp=warp, fps=fps, first_frame=start, frames=frames,
                          size=f"{w}x{h}", turb_version=__version__, **extra)
    if flow is not None:
        meta["frozen_flow"] = json.dumps(fm, sort_keys=True)
    bar = _Progress(frames) if progress else None
    try:
        write_container(sim.frames(img, frames, start=start, method=warp), path, h, w, c, fps=fps, codec=codec,
                        crf=crf, bit_depth=bit_depth, metadata=meta, on_frame=bar.step if bar else None)
    finally:
        if bar:
            bar.close()
    return sim, [path]


def cmd_video(args):
    from .videoio import OTHER_VIDEO_EXT, is_container
    container = is_container(args.output)
    flow = _flow(args)
    if os.path.splitext(args.output)[1].lower() in OTHER_VIDEO_EXT:
        raise ValueError(f"output {args.output!r}: video containers supported are .mkv and .mp4")
    if container:
        from .videoio import check_container_args
        check_container_args(args.output, args.codec, args.crf, args.bit_depth, args.fps)
    elif args.codec is not None or args.crf is not None or args.bit_depth != 8:
        raise ValueError("--codec, --crf and --bit-depth are for .mkv/.mp4 outputs")
    _check_frames(args.start, args.frames, "--start")  # before the input is read or a folder made
    img = _load_input(args.input)
    p = _params(args)

    def on_term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    done = []
    try:
        sim, paths = run_video(img, p, args.output, args.frames, start=args.start, seed=args.seed,
                               method=args.method, warp=args.warp, fmt=args.format, half=args.half,
                               compression=args.compression, save_fields=args.save_fields, device=args.device,
                               tolerance=args.tolerance, fps=args.fps, codec=args.codec, crf=args.crf,
                               bit_depth=args.bit_depth, writers=args.writers, blur=args.blur, flow=flow)
        done = paths
    except KeyboardInterrupt:
        if container:
            print(f"\ninterrupted; {args.output} is finalised with the frames computed so far",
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


def validate(params, shape=(256, 256), frames=400, seed=0, out_dir=".", device=None, methods=("exact", "paper")):
    """Paper Fig. 13: the estimator of Eq. 41 over many fields against theory (Eq. 15)
    and the realised covariance, for each method. Writes validate.png and validate.json."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .device import Context
    from .physics import correlation
    from .simulator import Simulator

    ctx = Context(device)
    H, W = shape
    lags = np.unique(np.round(np.geomspace(1, W - 1, 24)).astype(int))
    eta = lags / params.f_theta_d_px
    bp, bq = correlation(eta, params.rho)
    result = {"params": params.as_dict(), "shape": list(shape), "frames": frames, "eta": eta.tolist(),
              "b_par": bp.tolist(), "b_perp": bq.tolist(), "methods": {}}
    fig, axes = plt.subplots(1, len(methods), figsize=(6 * len(methods), 4.2), dpi=110, squeeze=False)
    for ax, m in zip(axes[0], methods):
        sim = Simulator(params, shape, method=m, seed=seed, context=ctx)
        acc_p = np.zeros(len(lags))
        acc_q = np.zeros(len(lags))
        for i in range(frames):
            f = sim.field(i).astype(np.float64)
            for j, l in enumerate(lags):
                acc_p[j] += np.mean(f[:, : W - l, 0] * f[:, l:, 0])
                acc_q[j] += np.mean(f[:, : W - l, 1] * f[:, l:, 1])
        s2 = sim.sigma_px ** 2 if sim.sigma_px > 0 else 1.0
        ep, eq = acc_p / frames / s2, acc_q / frames / s2
        rp, rq = sim.realized_correlation(lags, "x")
        result["methods"][m] = {"empirical_par": ep.tolist(), "empirical_perp": eq.tolist(),
                                "realized_par": rp.tolist(), "realized_perp": rq.tolist(),
                                "covariance_error": sim.covariance_error,
                                "variance_error": sim.variance_error}
        ax.plot(eta, bp, "k-", label="b∥ theory (Eq. 15)")
        ax.plot(eta, bq, "k--", label="b⊥ theory")
        ax.plot(eta, rp, "C0-", lw=1, label="b∥ realised (exact)")
        ax.plot(eta, rq, "C1-", lw=1, label="b⊥ realised")
        ax.plot(eta, ep, "C0o", ms=4, label=f"b∥ empirical, {frames} fields (Eq. 41)")
        ax.plot(eta, eq, "C1s", ms=4, label="b⊥ empirical")
        ax.set_xscale("log")
        ax.set_xlabel("η = |v| / (f θ_D)")
        ax.set_title(f"{m}: covariance error {sim.covariance_error:.3g}")
        ax.legend(fontsize=7)
    fig.suptitle(f"Paper Fig. 13 check, {H}x{W}, σ = {params.sigma_px:.2f} px")
    fig.tight_layout()
    os.makedirs(out_dir, exist_ok=True)
    png = os.path.join(out_dir, "validate.png")
    _save_fig(fig, png)
    js = os.path.join(out_dir, "validate.json")
    with open(js + ".tmp", "w") as fh:
        json.dump(result, fh, indent=1)
    os.replace(js + ".tmp", js)
    return png, js, result


def cmd_validate(args):
    flow = _flow(args)
    if flow is None and args.plot is not None:
        raise ValueError("--plot is for validate --wind (the Fig. 13 check writes OUTPUT/validate.png)")
    if flow is not None:
        return _cmd_validate_flow(args, flow)
    p = _params(args)
    size = 256 if args.size is None else args.size
    frames = 400 if args.frames is None else args.frames
    png, js, res = validate(p, (size, size), frames, args.seed, args.output, args.device)
    for m, r in res["methods"].items():
        print(f"{m}: realised covariance error {r['covariance_error']:.4g}, variance error {r['variance_error']:.3g}")
    print(f"wrote {png} and {js}")
    return 0


def _cmd_validate_flow(args, flow):
    from .flow_cli import agreement_line, layer_lines, validate_flow
    size = 128 if args.size is None else args.size
    samples = 48 if args.frames is None else args.frames
    if not 16 <= size <= 4096:
        raise ValueError(f"--size {size}: must be in 16..4096 for validate --wind")
    if not 2 <= samples <= 100000:
        raise ValueError(f"--frames {samples}: the Monte Carlo samples must be in 2..100000")
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise ValueError(f"--plot {args.plot!r}: must be a .png path")
    p = _params(args)
    bar = _Progress(samples)
    try:
        png, js, res = validate_flow(p, (size, size), flow, samples=samples, seed=args.seed, out_dir=args.output,
                                     device=args.device, plot=args.plot, progress=lambda i, n: bar.step())
    finally:
        bar.close()
    f = res["flow"]
    print(f"frozen flow {size}x{size}, {f['n_layers']} layers at {f['frame_rate']:g} fps, "
          f"boiling {f['boiling']:g} 1/s:")
    for line in layer_lines(f["layers"]):
        print(line)
    a = res["agreement"]
    print(f"temporal error (max |realised - theory|) {res['temporal_error']:.3g}, "
          f"spatial covariance error {res['covariance_error']:.3g}")
    print(agreement_line(a, samples))
    print(f"wrote {png} and {js}")
    return 0


#: the demo's correlated clip: wind (m/s, x right), frame rate and length (0.9..4.8 px/frame for fig10)
DEMO_WIND, DEMO_FPS, DEMO_WIND_FRAMES = (0.15, 0.0), 25.0, 36


def cmd_demo(args):
    """The built-in example: the test chart through the fig10 preset."""
    import numpy as np

    from .chart import test_chart
    from .imageio import write_gif, write_image
    out = args.output
    _check_out_dir(out)
    args.json = False
    cmd_info(args)
    img = test_chart(512, 512)
    p = _params(args)
    frames_dir = os.path.join(out, "frames")
    sim, paths = run_video(img, p, frames_dir, args.frames, seed=args.seed, fmt=args.format, compression="zip",
                           blur=args.blur, tolerance=args.tolerance)
    print(f"wrote {len(paths)} frames to {frames_dir}/ (sigma = {sim.sigma_px:.2f} px, "
          f"f theta_D = {p.f_theta_d_px:.2f} px, realised covariance error {sim.covariance_error:.3g}, blur {sim.blur})")
    first = sim.render(img, 0)
    side = np.concatenate([img, np.ones((img.shape[0], 8, 3), np.float32), first], axis=1)
    print("wrote", write_image(os.path.join(out, "before_after.png"), side))
    preview = [sim.render(img, i) for i in range(min(args.frames, 24))]
    print("wrote", write_gif(os.path.join(out, "preview.gif"), preview))
    # frozen flow (issue 12): the same scene with a light crosswind, frames correlated in time
    from .flow_cli import flow_metadata, layer_lines
    from .simulator import Simulator
    with Simulator(p, img.shape[:2], seed=args.seed, tolerance=args.tolerance, blur=args.blur, wind=DEMO_WIND,
                   frame_rate=DEMO_FPS) as fsim:
        clip = [f for _, f in fsim.frames(img, DEMO_WIND_FRAMES)]
        fm = flow_metadata(fsim)
        # (no temporal_error here: at 512^2 it costs ~30 s; turb validate --wind reports it)
        print(f"frozen flow: wind {DEMO_WIND} m/s at {DEMO_FPS:g} fps, {DEMO_WIND_FRAMES} frames:")
        for line in layer_lines(fsim.layers):
            print(line)
    print("wrote", write_gif(os.path.join(out, "preview_wind.gif"), clip, fps=DEMO_FPS))
    try:
        from . import __version__
        from .videoio import scene_metadata, write_container
        meta = scene_metadata(p, seed=args.seed, fps=DEMO_FPS, frames=len(clip), wind=fm["wind"],
                              n_layers=fm["n_layers"], turb_version=__version__)
        meta["frozen_flow"] = json.dumps(fm, sort_keys=True)
        mp4 = os.path.join(out, "preview_wind.mp4")
        write_container(enumerate(clip), mp4, img.shape[0], img.shape[1], img.shape[2], fps=DEMO_FPS, metadata=meta)
        print("wrote", mp4)
    except ImportError:
        print("(preview_wind.mp4 skipped: writing .mp4 needs PyAV, pip install av)")
    print("wrote", plot_correlation(os.path.join(out, "fig4_correlation.png")))
    return 0


def cmd_dataset(args):
    from . import dataset

    def on_term(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        res = dataset.generate(args.config, args.output, workers=args.workers, scheduler=args.scheduler,
                               progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"\ninterrupted; complete shards are kept in {args.output}; run the same command "
              f"again to finish (complete shards are verified and skipped)", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    t = res["timing"]
    print(f"wrote {res['samples']} samples in {res['shards']} shards to {args.output} "
          f"({res['written']} written, {res['skipped']} already complete; {res['seconds']:.1f} s; "
          f"plans built {t['plans_built']})")
    return 0


INDEX_MAX = 2**63 - 1  # frame indices are int64 in the C API


def _check_frames(start, frames=1, start_flag="--index"):
    """A frame range start .. start + frames - 1 inside 0..2**63 - 1, or a one-line ValueError."""
    if not 0 <= start <= INDEX_MAX:
        raise ValueError(f"{start_flag} {start}: must be a frame index in 0..{INDEX_MAX}")
    if frames < 1:
        raise ValueError(f"--frames {frames}: must be >= 1")
    if frames - 1 > INDEX_MAX - start:
        raise ValueError(f"{start_flag} {start} --frames {frames}: the last frame start + frames - 1 must be "
                         f"<= {INDEX_MAX}, i.e. --frames <= {INDEX_MAX - start + 1} for this start")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="turb", description=(
        "Turbulence-induced image distortion (Schwartzman et al., ICCP 2017) on OpenCL. "
        "Scenes are given in SI units, starting from a preset of the paper."))
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("render", help="distort one image (frame --index of the scene)")
    p.add_argument("input", help='image (EXR, PNG, TIFF, JPEG) or "chart" for the built-in test chart')
    p.add_argument("-o", "--output", required=True, help="output image (.exr, .png, .tif, .jpg)")
    p.add_argument("--index", type=int, default=0, help="frame index, 0..2**63-1 (default 0)")
    p.add_argument("--save-field", default=None, metavar="F.exr", help="also write the field (dx, dy) as EXR")
    _add_scene_args(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("video", help="stream N independent distorted frames to a folder")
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
    _add_flow_args(p, fps=False)
    _add_scene_args(p)
    p.set_defaults(func=cmd_video)

    p = sub.add_parser("validate", help="paper Fig. 13: empirical vs theoretical correlation "
                                        "(with --wind: the space-time correlation of frozen flow)")
    p.add_argument("--frames", type=int, default=None,
                   help="fields in the estimate (default 400); with --wind: Monte Carlo samples, each one seed "
                        "and a random start frame (default 48)")
    p.add_argument("--size", type=int, default=None, help="field size N (N x N; default 256, with --wind 128)")
    p.add_argument("-o", "--output", default="validate-out", help="output folder")
    p.add_argument("--plot", default=None, metavar="PNG",
                   help="with --wind: the plot's path (default OUTPUT/validate_flow.png)")
    _add_flow_args(p)
    _add_scene_args(p)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("info", help="print the physics of a scene (q, gamma, sigma, theta_D, rho, r0, theta0, blur)")
    _add_scene_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    _add_flow_args(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("plot-correlation", help="plot b_par, b_perp against eta (paper Fig. 4)")
    p.add_argument("-o", "--output", default="fig4_correlation.png", help="PNG path")
    p.add_argument("--rho", default="4,10", help="comma-separated rho values")
    p.add_argument("--eta-max", type=float, default=60.0)
    p.set_defaults(func=cmd_plot_correlation)

    p = sub.add_parser("dataset", help="training set: clean/distorted/field shards + manifest, on Dask")
    p.add_argument("config", help="dataset config, .json or .toml (see docs/dataset.md)")
    p.add_argument("-o", "--output", required=True, help="output folder (an unfinished one is completed)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per OpenCL device; 0: no Dask, this process)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS", help="join a running Dask scheduler")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser("devices", help="list OpenCL devices")
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("demo", help="the built-in example: test chart, fig10, frames + before/after + preview")
    p.add_argument("-o", "--output", default="demo-out", help="output folder")
    p.add_argument("--frames", type=int, default=50)
    p.add_argument("--format", default="exr", choices=["exr", "png"], help="frame files (default exr)")
    _add_scene_args(p)
    p.set_defaults(func=cmd_demo)

    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (_errors.TurbError, ValueError, TypeError, OSError) as e:
        print(f"turb: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
