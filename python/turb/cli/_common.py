"""What the subcommands of ``turb`` share: the scene and frozen-flow options, the scene
and flow they describe, the input image, the output folder check, the progress bar and
the figure writer."""

import os
import sys
import time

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


def add_scene_args(p):
    """The scene options (--preset and the physical values), --seed, --method, --tolerance,
    --warp, --blur, --geometry and --device."""
    g = p.add_argument_group("scene (SI units; start from --preset, override any value)")
    g.add_argument("--preset", default="fig10", help="fig10 (paper Sec. 4.3, default), fig11, fig12 (Table 1)")
    for opt, _, h in _PHYS:
        g.add_argument(opt, type=float, default=None, help=h)
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--method", default="exact", choices=["exact", "two_scale", "paper", "single_grid"],
                   help="field synthesis method (default exact: two-scale, error within --tolerance)")
    p.add_argument("--tolerance", type=float, default=1e-3,
                   help="largest covariance error accepted, in units of sigma^2 (default 1e-3; picks the grids)")
    p.add_argument("--warp", default="scatter", choices=["scatter", "gather"], help="warp method")
    p.add_argument("--blur", default="auto", choices=["auto", "none", "mean", "random", "auto_random"],
                   help="short-exposure blur after the warp (default auto: the planner decides, see turb info; "
                        "none = tilt only, the paper's frames; random = per-frame random, spatially varying PSFs)")
    p.add_argument("--geometry", default="spherical", choices=["spherical", "paper"],
                   help="two-beam path geometry of the correlation (docs/geometry.md; default spherical, derived; "
                        "paper = Eq. (12) as printed, the frames of releases up to 0.3)")
    p.add_argument("--device", default=None, help='OpenCL device: "P:D" or a name substring')


def add_camera_args(p):
    """--sensor and --wavelengths (docs/sensor.md, docs/colour.md; checked by camera_options)."""
    g = p.add_argument_group("camera (default: no sensor, one wavelength for all channels)")
    g.add_argument("--sensor", default=None, metavar="JSON",
                   help='camera sensor after the blur: a JSON object of turb.Sensor fields, e.g. '
                        '\'{"read_noise": 3, "adc_bits": 12, "tone": "srgb"}\' ("{}" = the defaults)')
    g.add_argument("--wavelengths", default=None, metavar="L1,L2,L3",
                   help="one wavelength in metres per channel of the image (e.g. 610e-9,550e-9,465e-9): "
                        "each channel blurred at its own, the tilt shared")


def camera_options(args):
    """The Simulator keywords of --sensor and --wavelengths (ValueError naming the option)."""
    import json
    out = {}
    if args.sensor is not None:
        try:
            s = json.loads(args.sensor)
        except json.JSONDecodeError as e:
            raise ValueError(f"--sensor: not JSON ({e}): give an object such as '{{\"read_noise\": 3}}'") from None
        if not isinstance(s, dict):
            raise ValueError(f"--sensor: must be a JSON object of turb.Sensor fields, got {args.sensor!r}")
        from ..sensor import Sensor
        try:
            out["sensor"] = Sensor.from_any(s)
        except (TypeError, ValueError) as e:
            raise ValueError(f"--sensor: {e}") from None
    if args.wavelengths is not None:
        try:
            out["wavelengths"] = [float(x) for x in args.wavelengths.split(",")]
        except ValueError:
            raise ValueError(f"--wavelengths: must be comma-separated numbers in metres, got "
                             f"{args.wavelengths!r}") from None
    return out


def add_flow_args(p, fps=True, exposure=False):
    """--wind/--wind-profile/--layers/--boiling (frozen flow, docs/frozen_flow.md; checked by turb/cli/flow.py),
    and --exposure (docs/exposure.md) where frames are rendered (exposure=True)."""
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
    if exposure:
        g.add_argument("--exposure", type=float, default=None, metavar="SECONDS",
                       help="exposure time in s, >= 0 (default 0: instantaneous frames); needs --wind: each frame "
                            "is the mean of the image warped over [t, t + exposure] (docs/exposure.md)")


def scene_params(args):
    """The turb.Params of the parsed scene options: the preset with the values given."""
    from ..params import preset
    p = preset(args.preset)
    changes = {name: getattr(args, name) for _, name, _ in _PHYS if getattr(args, name) is not None}
    return p.replace(**changes) if changes else p


def flow_options(args):
    """The checked frozen-flow options of ``args`` (turb.cli.flow.flow_settings), None without wind."""
    from .flow import flow_settings
    return flow_settings(args)


def load_input(path):
    """The input image as float32 (H, W, C): a file, or the 512 x 512 test chart for "chart"."""
    return load_input_channels(path)[0]


def load_input_channels(path):
    """The input image and its channel names, ``(array, names)``
    (turb.io.images.read_image_channels; the test chart for "chart")."""
    from ..chart import test_chart
    from ..io.images import default_channels, read_image_channels
    if path == "chart":
        a = test_chart(512, 512)
        return a, default_channels(a.shape[2] if a.ndim == 3 else 1)
    return read_image_channels(path)


INDEX_MAX = 2**63 - 1  # frame indices are int64 in the C API


def check_frames(start, frames=1, start_flag="--index"):
    """A frame range start .. start + frames - 1 inside 0..2**63 - 1, or a one-line ValueError."""
    if not 0 <= start <= INDEX_MAX:
        raise ValueError(f"{start_flag} {start}: must be a frame index in 0..{INDEX_MAX}")
    if frames < 1:
        raise ValueError(f"--frames {frames}: must be >= 1")
    if frames - 1 > INDEX_MAX - start:
        raise ValueError(f"{start_flag} {start} --frames {frames}: the last frame start + frames - 1 must be "
                         f"<= {INDEX_MAX}, i.e. --frames <= {INDEX_MAX - start + 1} for this start")


def check_out_dir(d):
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


class Progress:
    """A one-line progress bar on stderr: frames done and frames per second."""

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


def save_fig(fig, path):
    """Write the matplotlib figure ``fig`` to ``path`` as PNG, atomically, and close it."""
    import matplotlib.pyplot as plt

    from ..io.atomic import atomic_open
    try:
        if os.path.isdir(path):  # else the rename fails naming the temporary file
            raise ValueError(f"output {os.fspath(path)!r} is a folder: give the path of a .png file")
        with atomic_open(path, "wb") as fh:
            fig.savefig(fh, format="png")  # PNG whatever the extension, as the plots always were
    finally:
        plt.close(fig)
