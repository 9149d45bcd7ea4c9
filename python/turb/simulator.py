"""Distortion fields for one scene: the Python face of a libturb plan."""

from __future__ import annotations

import atexit
import numbers
import queue
import threading
import weakref
from typing import Any, Iterator, Sequence

import numpy as np

from . import _turb
from . import physics as _physics
from ._errors import InvalidArgumentError
from .device import Context
from .params import Params
from .sensor import Sensor
from .warp import prepare_image

#: The depth scene's class factory, set by turb.depth_render when it is imported.
_DEPTH_CLASS: list = []

#: Largest frame index (int64 in the C API).
INDEX_MAX = 2**63 - 1

# "two_scale" names the default method for what it is; "exact" is its older name (same plans, same bits).
METHODS = {"exact": 0, "two_scale": 0, "paper": 1, "single_grid": 2}
BLURS = {"none": 0, "mean": 1, "random": 2, "auto": 3, "auto_random": 4}
_DIRECTIONS = ("x", "y", "diag")


def _int(name: str, v: Any, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(v).__name__}")
    v = int(v)
    if lo is not None and v < lo:
        raise ValueError(f"{name} = {v}: must be >= {lo}" if hi is None else f"{name} = {v}: must be in {lo}..{hi}")
    if hi is not None and v > hi:
        raise ValueError(f"{name} = {v}: must be in {lo}..{hi}")
    return v


def _index(v: Any, name: str = "index") -> int:
    """A frame index: an int in 0..2**63 - 1 (the C API's int64)."""
    return _int(name, v, 0, INDEX_MAX)


WARP_METHODS = {"scatter": 0, "gather": 1}


def _seed(v: Any, name: str = "seed") -> int:
    """A noise seed: an int in [0, 2**64)."""
    v = _int(name, v, 0)
    if v >= 2**64:
        raise ValueError(f"{name} = {v}: must be < 2**64")
    return v


def _wavelengths(v: Any) -> "tuple[float, ...] | None":
    """None, or 1..16 wavelengths [m] in (0, 1e-3], one per channel."""
    if v is None:
        return None
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__"):
        raise TypeError(f"wavelengths must be a sequence of 1..16 wavelengths in metres, got {type(v).__name__}")
    v = list(np.asarray(v, dtype=object).ravel()) if isinstance(v, np.ndarray) else list(v)
    if not 1 <= len(v) <= 16:
        raise ValueError(f"wavelengths: {len(v)} given, must be 1..16 (one per channel)")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, numbers.Real):
            raise TypeError(f"wavelengths[{i}] must be a real number [m], got {type(x).__name__}")
        x = float(x)
        if not (np.isfinite(x) and 0 < x <= 1e-3):
            raise ValueError(f"wavelengths[{i}] = {x!r} m: must be in (0, 1e-3] (metres, e.g. 450e-9)")
        out.append(x)
    return tuple(out)


STAGES = {"warp": 1, "blur": 2, "sensor": 4}


def _stages(v: Any) -> int:
    """None (all) or a non-empty sequence of distinct names from STAGES -> the C bit mask."""
    if v is None:
        return 7
    if isinstance(v, str) or not isinstance(v, (list, tuple)):
        raise TypeError(f"stages must be a list or tuple of names from {list(STAGES)}, got {v!r}")
    if not v or len(set(v)) != len(v) or any(s not in STAGES for s in v):
        raise ValueError(f"stages = {v!r}: must be a non-empty list of distinct names from {list(STAGES)}")
    return sum(STAGES[s] for s in v)


def _choice(name: str, v: Any, table: dict) -> int:
    """The C code of one of the names in ``table`` (synthesis or warp method)."""
    if not isinstance(v, str) or v not in table:
        raise ValueError(f"{name} = {v!r}: must be one of {sorted(table)}")
    return table[v]


def _flow_options(wind, frame_rate, layers, boiling, method):
    """(wind samples or None, frame_rate, n_layers, boiling) for the plan, validated."""
    if wind is None:
        if layers is not None or boiling != 0:
            raise ValueError("layers and boiling are frozen-flow options: they need wind=(vx, vy) or a wind profile")
        _physics._real("frame_rate", frame_rate)
        return (None, 30.0, 0, 0.0)
    from .layers import _wind_array
    if method != "exact":
        raise ValueError(f"wind: frozen flow needs method='exact', not {method!r}")
    fr = _physics._real("frame_rate", frame_rate)
    if not 0 < fr <= 1e9:
        raise ValueError(f"frame_rate = {fr!r} Hz: must be in (0, 1e9]")
    n = 0 if layers is None else _int("layers", layers, 1)
    if n > 16:
        raise ValueError(f"layers = {n}: must be in 1..16")
    b = _physics._real("boiling", boiling)
    if not 0 <= b <= 1e12:
        raise ValueError(f"boiling = {b!r} 1/s: must be in [0, 1e12]")
    return (_wind_array(wind), fr, n, b)


def _exposure_options(exposure, exposure_step, wind):
    """(exposure [s], exposure_step [px]) for the plan, validated."""
    e = _physics._real("exposure", exposure)
    if not (np.isfinite(e) and 0 <= e <= 1e6):
        raise ValueError(f"exposure = {e!r} s: must be finite, in [0, 1e6]")
    st = _physics._real("exposure_step", exposure_step)
    if not (np.isfinite(st) and (st == 0 or 0.01 <= st <= 1000)):
        raise ValueError(f"exposure_step = {st!r} px: must be 0 (default 0.5) or in [0.01, 1000]")
    if e > 0 and wind is None:
        raise ValueError(f"exposure = {e!r} s: needs wind (independent frames have no time between them)")
    return (float(e), float(st))


class Simulator:
    """Draws turbulence distortion fields for a scene (plan once, frames cheaply).

    Parameters
    ----------
    params : Params
        The scene's physics.
    shape : tuple of int
        Image size (H, W), each in 1..16384.
    tolerance : float, optional
        Largest covariance error over the image's lags the user accepts, in units of σ²
        (default 1e-3). For ``"exact"`` it picks the grids (see :meth:`plan_report`); the
        error reached is measured exactly and reported by :attr:`covariance_error`.
    method : {"exact", "two_scale", "paper", "single_grid"}, optional
        ``"exact"`` (default; ``"two_scale"`` is the same method by what it is): two-scale synthesis from the closed-form spectrum of the
        curl-free field (docs/two_scale.md); ``"paper"``: the paper's recipe (Secs. 5–6),
        the baseline; ``"single_grid"``: the closed-form spectrum on one 2U grid (the
        simpler method ``"exact"`` replaced, error ~0.01).
    seed : int, optional
        Seed of the counter-based noise; frame ``i`` is a pure function of (seed, i).
    device : str, optional
        OpenCL device (see :class:`turb.Context`); ignored when ``context`` is given.
    context : Context, optional
        Share one device context (and its compiled programs) between simulators.
    grid_factor, refine_cells, refine_sub : int, optional
        Expert controls of the FFT grid size and the low-frequency refinement of
        ``"single_grid"`` (``grid_factor`` also for ``"paper"``; 0 = default).
    measure_error : bool, optional
        Compute the realised covariance at creation (default True).
    profile : bool, optional
        Print the per-stage frame times to stderr when the simulator is closed
        (``TURB_PROFILE`` in the environment overrides it).
    blur : {"auto", "none", "mean", "random", "auto_random"}, optional
        Short-exposure blur after the warp (docs/blur.md). ``"mean"``: the mean tilt-removed
        PSF of the scene (so that blur plus tilt give the long exposure on average);
        ``"none"``: tilt only, the paper's frames bit for bit; ``"auto"`` (default): the
        planner picks none when the blur changes no sampled frequency by more than
        ``tolerance``, else mean (:meth:`plan_report` says why). ``"random"``: per-frame
        random, spatially varying tilt-removed PSFs from layered phase screens of the same
        Cn^2 path, whose frame average is the mean PSF (asked for explicitly; ``auto``
        never picks it; see :meth:`blur_psfs`).
        ``"auto_random"``: as ``"auto"``, and ``"random"`` where the predicted pixel
        sharpness variance ``blur_info["scales"]["pixel_sharpness_cv"] ** 2`` exceeds
        ``tolerance`` (one wavelength only; docs/blur.md "What auto picks").
    geometry : {"spherical", "paper"}, optional
        Two-beam path geometry of the correlation model (docs/geometry.md).
        ``"spherical"`` (default): derived from the two beams' rays (M = 2 eta xi / (1 - xi),
        outer scale read on the footprint), agreeing with an independent real-space
        computation to ~1e-4. ``"paper"``: Eq. (12) as printed (M = 2 eta xi (1 - xi)), the
        frames of versions up to 0.3 bit for bit.
    wind : None, (vx, vy) or array_like of shape (n, 3), optional
        Frozen flow (docs/frozen_flow.md). ``None`` (default): independent frames, bit for
        bit as before. Else the crosswind in m/s in the scene plane (x to the image's
        right, y down), constant or as samples (ξ, vx, vy) along the path (ξ = distance
        from the camera / L, linearly interpolated). The path is cut into ``layers``
        layers of equal ∫Cn²Q dξ; each layer's field moves with the wind at its centre,
        v·f/(z·p) px/s at distance z, so frame t+1 is frame t moved layer by layer.
        Method ``"exact"`` only.
    frame_rate : float, optional
        Frames per second of the video (default 30), for the layers' shifts per frame.
    layers : int, optional
        Number of layers moved separately, 1..16 (default 4).
    boiling : float, optional
        Eddy decorrelation rate [1/s] >= 0 (default 0: pure frozen flow). Each layer's
        screen is crossfaded into a fresh one over 2·frame_rate/boiling frames (an
        empirical lifetime model; the temporal envelope is in docs/frozen_flow.md).
        With 0 a layer's fine scales translate rigidly for as long as the video runs (a
        fixed field of the layer's frame read through moving windows; ``rigid``,
        ``window_frames``, ``reach_px`` and ``rigid_noises``, 2 where the pixel grid folds
        aliases, in :attr:`layers`), and only its coarse part is
        renewed as its grid's wrap margin requires (``screen_life_frames_coarse``).
        Folded aliases then move with their own phase: ``alias_groups`` ± pairs of alias
        groups per layer (wind along an axis or a diagonal), ``alias_rest`` the alias power
        [sigma^2] left moving with its cell's phase (-1: a wind along neither, all of it).
    max_memory : int, optional
        Bytes: refuse (:class:`turb.TooLargeError`, with the estimate and the limit) a plan
        whose estimated host or device memory exceeds this. Without it only the device's
        memory and the machine's (physical memory, ``ulimit -v``) limit the plan. The
        estimate is ``info["memory_host"]`` / ``info["memory_device"]`` (per-frame buffers
        counted for 4 channels; on a CPU device the device's buffers are host memory).
    sensor : turb.Sensor or dict, optional
        Camera sensor after the blur (docs/sensor.md): exact Poisson shot noise, full well,
        read noise, dark current, ADC and tone curve, drawn counter-based so frame t stays a
        pure function of (seed, t). ``None`` (default): no sensor, frames bit for bit as
        before. A dict holds :class:`turb.Sensor` fields (the others keep their defaults).
    wavelengths : sequence of float, optional
        Colour (docs/colour.md): one wavelength [m] per channel, e.g. ``(610e-9, 550e-9,
        465e-9)``; images must then have that many channels. Each channel is blurred (mean
        short-exposure PSF and diffraction) at its own wavelength; the tilt is shared, drawn at
        ``params.wavelength``. ``None`` (default): every channel at ``params.wavelength``, bit
        for bit as before. Not with ``blur="random"``.
    exposure : float, optional
        Exposure time [s] >= 0 (default 0: instantaneous frames, bit for bit as before;
        docs/exposure.md). Needs ``wind``. Rendered frame t is the mean of the image warped
        by the moving atmosphere over [t, t + exposure·frame_rate] frames, on sub-frames
        the planner places so that the displacement changes by at most ``exposure_step``
        px rms between them (from the layers' speeds through their space-time
        correlation; each screen life is also sampled 8 times); the blur is applied once
        per frame. An exposure longer than the frame interval is allowed: consecutive
        frames then integrate overlapping windows. A still atmosphere (wind 0, no
        boiling) gives the instantaneous frames at no extra cost. :meth:`field` stays the
        instantaneous field of frame t.
    exposure_step : float, optional
        Largest rms change of the displacement between sub-frames [px], in [0.01, 1000]
        (default 0.5).
    depth : array_like, shape (H, W), optional
        Scene with depth (docs/depth.md): the range [m] of every pixel's scene point along
        its ray (>= 0; inf or anything beyond ``params.distance`` takes the field at the
        end of the turbulent path; 0 gives no distortion). ``None`` (default): one range,
        ``params.distance``, as before. Range planes (flat scenes moved to each plane's
        range, spherical geometry, drawn jointly: depth_noise) are blended per pixel
        (depth_weights). Method ``"exact"`` only; no exposure yet. With ``wind`` the planes
        share frozen-flow layers cut once from the farthest range's path (docs/depth.md,
        "Frozen flow with depth"). Blur ``"mean"`` (and ``"auto"`` where it picks mean at the
        farthest range) gives each pixel the mean blur of its range (blur planes blended per
        pixel, docs/depth.md "Blur with depth"); ``"random"`` is refused. ``sensor`` applies
        after the blur as for a flat scene; with ``wavelengths`` every channel takes the one
        depth field (the tilt is shared, docs/colour.md) and its own wavelength's blur. The attributes ``planes``,
        ``depth_interpolation_error``, ``depth_error`` and :meth:`realised_depth_covariance`
        say what it realises.
    depth_tolerance : float, optional
        Largest range-interpolation error accepted [units of sigma(R) sigma(R')]; the
        number of planes is the fewest that meets it: of 2, 3, 4, ... (up to 6) with
        ``"joint"`` and ``"blup"`` weights, else the first of 2, 3, 5, 9, 17 (default 1e-2:
        6 planes over a 10x range span at fig10). With a blur, also the largest error of
        the blended OTF the blur planes are refined to (max over the pixel band).
    depth_planes : int, optional
        Fix the number of planes (1..64) instead.
    max_planes : int, optional
        Most planes the tolerance may ask for (1..64, default 17; 5 with ``"joint"`` and ``"slabs"``).
    depth_noise : {"joint", "shared", "slabs"}, optional
        ``"joint"`` (default): the planes are drawn jointly on the device, P noises mixed per
        Fourier cell by the Cholesky factor of the planes' two-range coherence, so two
        planes have the physics' cross-spectrum (one synthesis per plane; at most 5 planes
        from the tolerance); ``"shared"``: every plane filters the same white noise (one
        synthesis per plane; too coherent between ranges); ``"slabs"``: one noise per slab of the path between consecutive planes, so
        that ranges share only the air they both cross (P(P+1)/2 syntheses; much closer to
        the two-range physics, see ``depth_error``).
    depth_weights : {"blup", "blup0", "linear"}, optional
        How a pixel at range R blends the planes (docs/depth.md, "Weights in range").
        ``"blup"`` (the default with ``"joint"``): the best linear predictor of the field at
        R from all planes (the two-range physics at a lag of 0-2 px), partly rescaled towards
        sigma(R)²; when the planner picks the count, the last plane lies inside the far end
        of the range. ``"blup0"``: the zero-lag predictor on planes over the whole range
        (the frames of the earlier ``"blup"`` bit for bit). ``"linear"`` (the only rule of
        ``"shared"`` and ``"slabs"``): linear in log R between the two planes around R,
        rescaled to sigma(R)². All give a plane's own field on a plane.
    near_object : {"geometric", "rytov"}, optional
        Model of the layers near the object under ``geometry="spherical"``
        (docs/geometry.md, "Limit of the model near the object"). ``"geometric"``
        (default): geometric optics down to the object, the frames of earlier versions bit
        for bit. ``"rytov"``: each layer's phase is filtered by first-order wave optics at
        the scene's Fresnel number q (cos²(K² r_F²/4π), the factor inside γ(q) of Eq. 3),
        which removes about half of the sub-pixel power the geometric form folds into
        alias rings. σ is unchanged. Not with ``wind``.
    blur_basis_tolerance : float, optional
        ``blur="random"`` only (docs/blur.md, "Convolution by a PSF basis"). ``0`` (default):
        the exact operator, by the direct sum of M² taps per pixel or the patch tiles
        (``blur_convolution``). In
        (0, 0.5]: a low-rank basis of the frame's PSFs applied by FFT convolutions wherever
        the cost model finds it cheaper, with every pixel PSF's l1 error at most this, so
        each output pixel within ``blur_basis_tolerance × max|image|`` of the direct sum.
        ``blur_info["random"]`` reports the choice, the basis size and the bound.
    blur_convolution : {"auto", "basis", "direct", "tiles"}, optional
        ``blur="random"`` only (docs/blur.md, "Convolution by patch tiles"). ``"auto"``
        (default) lets the cost model pick, per plan, the direct sum or the patch tiles (FFT
        tiles, one per patch or one per cell between 4 patch centres, whichever costs less; the
        direct sum's operator to float32 rounding; patch layout only) and,
        with ``blur_basis_tolerance > 0``, the basis per frame; ``"basis"`` takes the basis for
        every frame, ``"direct"`` the direct sum (the frames of earlier versions bit for bit),
        ``"tiles"`` the patch tiles wherever the layout is the patch layout.
    blur_phases : {"auto", "host", "device"}, optional
        ``blur="random"`` only (docs/blur.md, "Phases on the device"): where the patches' pupil
        phases are made. ``"auto"`` (default): kernels wherever the phase model allows
        (independent patch screens; layered screens stay on the host), on a CPU device for
        screens up to 256^2 (faster than the host's threads there, measured); ``"device"``:
        the kernels at any screen size; ``"host"``: the host's double path.
    blur_model : {"auto", "physical", "field"}, optional
        ``blur="random"`` only (docs/blur.md, "The breathing field"). ``"auto"`` (default): the
        field where ``blur_info["scales"]["pixel_decorrelation_px"]`` is at most 2 px (fig10/11/12)
        and no option excludes it (``boiling > 0``, ``blur_basis_tolerance``, ``blur_convolution``
        or ``blur_phases`` other than their defaults), else physical; ``blur_info["model"]`` and
        ``plan_report()`` say which and why. ``"physical"``: patch PSFs from layered pupil phases
        (the frames of earlier versions). ``"field"``: the sub-pixel regime's statistically
        equivalent per-pixel model, the mean PSF plus a Gaussian field ``c(x, t)`` times the
        mean PSF's breathing mode (its residual structure function scaled by ``1 + c``), the
        variance set by the planner's pixel sharpness CV, the correlation by its layer model,
        drifting with the flow's layers under ``wind`` (``boiling`` must be 0). Meant for
        scenes whose ``blur_info["scales"]["pixel_decorrelation_px"]`` is about 2 px or less
        (fig10/11/12); ``blur_info["field"]`` reports the design.

    Attributes
    ----------
    sigma_px : float
        Target standard deviation of each displacement component [px] (Eq. 1).
    covariance_error : float
        Largest |realised correlation − b| over all lags inside the image.
    variance_error : float
        Largest |realised variance/σ² − 1| over the two components.
    info : dict
        Grid sizes, number of waves, alias terms, creation time, ...
    blur : str
        The blur the planner chose (``"none"``, ``"mean"`` or ``"random"``).
    blur_info : dict
        Its grid, padding, the OTF's largest deviation from 1, and the scene's optics;
        ``blur_info["dropped_otf"]``: for ``"mean"`` on the DCT path, the largest OTF value
        of the frequency columns left out (below 1e-7; the frame's rms error from them is at
        most this times the image's rms), 0 when none are;
        for ``"random"`` also ``blur_info["random"]``: patch grid and spacing [px], PSF
        support, pupil sampling, layers; ``blur_info["model"]``: ``"physical"`` or
        ``"field"``, and for ``"field"`` ``blur_info["field"]`` instead of ``["random"]``:
        layers, kernel radius [px], field grid, sd of ``c`` (``sigma``), the sharpness
        ``gain``, the design correlation at 1 / 2 / 4 px (``corr``) and one frame later
        (``corr_frame``), the kernels' energy left out (``kernel_mass``), and with wind the
        fraction of the flow layers' shifts its layers drift at (``drift_fraction``) and the
        second-order theory's sharpness correlation one frame later that sets it
        (``corr_frame_theory``; absent where the theory does not apply, D/r0 > 36), the
        frames per crossfaded epoch (``epoch_frames``, chosen with the drift) and, where
        the theory sets both, the theory 1 to 4 frames later and the design there
        (``corr_lags_theory``, ``corr_lags``).
    exposure_subframes : int
        Sub-frames averaged per rendered frame (0 without exposure, 1 for a still
        atmosphere); ``info`` also has ``exposure_frames`` and ``exposure_step_px``.
    layers : list of dict
        Frozen flow: per layer its interval and centre ξ, share of the variance, wind,
        shift in px per frame, and the lives of its fine (pixel-grid) and coarse screens in
        frames with what set them (empty without ``wind``).
    """

    def __new__(cls, *args: Any, depth: Any = None, **kwargs: Any) -> "Simulator":
        # depth=None keeps the flat scene's class (and its frames bit for bit); the depth
        # scene's class registers itself (depth_render.py, imported by turb/__init__.py)
        if depth is not None and cls is Simulator:
            return super().__new__(_DEPTH_CLASS[0]())
        return super().__new__(cls)

    def __init__(self, params: Params, shape: Sequence[int], *, tolerance: float = 1e-3, method: str = "exact",
                 seed: int = 0, device: str | None = None, context: Context | None = None, grid_factor: int = 0,
                 refine_cells: int = 1, refine_sub: int = 3, measure_error: bool = True, profile: bool = False,
                 blur: str = "auto", geometry: str = "spherical", wind: Any = None, frame_rate: float = 30.0,
                 layers: int | None = None, boiling: float = 0.0, max_memory: int | None = None,
                 sensor: "Sensor | dict | None" = None, wavelengths: "Sequence[float] | None" = None,
                 exposure: float = 0.0, exposure_step: float = 0.0, depth: Any = None,
                 depth_tolerance: float | None = None, depth_planes: int | None = None, max_planes: int = 17,
                 depth_noise: str = "joint", near_object: str = "geometric", depth_weights: str | None = None,
                 blur_basis_tolerance: float = 0.0, blur_convolution: str = "auto", blur_phases: str = "auto",
                 blur_model: str = "auto"):
        if depth is not None:  # __new__ made a depth scene; its own __init__ runs instead
            raise TypeError("depth: use turb.Simulator(..., depth=...) (the depth scene class takes it)")
        if not isinstance(params, Params):
            raise TypeError(f"params must be turb.Params, got {type(params).__name__}")
        if not isinstance(shape, (tuple, list)) or len(shape) != 2:
            raise TypeError(f"shape must be a (height, width) tuple, got {shape!r}")
        h, w = (_int("shape[0] (height)", shape[0], 1), _int("shape[1] (width)", shape[1], 1))
        method_code = _choice("method", method, METHODS)
        _physics._geometry(geometry)
        near_code = _physics._near_object(near_object, geometry)
        if near_object == "rytov" and wind is not None:
            raise ValueError('near_object="rytov" with wind: frozen flow has geometric layers only')
        if method == "two_scale":
            method = "exact"
        blur_code = _choice("blur", blur, BLURS)
        if isinstance(blur_basis_tolerance, bool) or not isinstance(blur_basis_tolerance, (int, float)):
            raise TypeError(f"blur_basis_tolerance must be a number, got {type(blur_basis_tolerance).__name__}")
        if not (0 <= blur_basis_tolerance <= 0.5):
            raise ValueError(f"blur_basis_tolerance = {blur_basis_tolerance}: must be 0 (default: the direct sum) "
                             "or in (0, 0.5]")
        conv_code = _choice("blur_convolution", blur_convolution, {"auto": 0, "basis": 1, "direct": 2, "tiles": 3})
        phase_code = _choice("blur_phases", blur_phases, {"auto": 0, "host": 1, "device": 2})
        model_code = _choice("blur_model", blur_model, {"physical": 0, "field": 1, "auto": 2})
        if isinstance(tolerance, bool) or not isinstance(tolerance, numbers.Real):
            raise TypeError(f"tolerance must be a real number, got {type(tolerance).__name__}")
        self._seed = _seed(seed)
        flow = _flow_options(wind, frame_rate, layers, boiling, method)
        max_mem = 0 if max_memory is None else _int("max_memory", max_memory, 1, 2**63 - 1)
        self.sensor = Sensor.from_any(sensor)
        self.wavelengths = _wavelengths(wavelengths)
        if self.wavelengths is not None and blur == "random":
            raise ValueError('wavelengths with blur="random": the random blur renders one wavelength; '
                             'use blur="mean" or "auto" for colour')
        expo = _exposure_options(exposure, exposure_step, wind)
        if context is None:
            context = Context(device)
        elif not isinstance(context, Context):
            raise TypeError(f"context must be turb.Context, got {type(context).__name__}")
        self.context = context
        self._plan = None
        self._streams: "weakref.WeakSet[FrameStream]" = weakref.WeakSet()
        self._close_lock = threading.RLock()
        self.params = params
        self.shape = (h, w)
        self.method = method
        d = dict(params._inputs)
        d["cn2_profile"] = None if params.cn2_profile is None else params.cn2_profile.tolist()
        self._plan = _turb.Plan(context._ctx, d, h, w, method_code, float(tolerance),
                                _int("grid_factor", grid_factor, 0),
                                _int("refine_cells", refine_cells, -1),
                                _int("refine_sub", refine_sub, 0), bool(measure_error), bool(profile), blur_code,
                                _physics._geometry(geometry), *flow, max_mem,
                                None if self.sensor is None else self.sensor._c_dict(),
                                None if self.wavelengths is None else list(self.wavelengths), *expo, near_code,
                                float(blur_basis_tolerance), conv_code,
                                getattr(self, "_flow_layers", None),  # prescribed layers (depth_flow.py)
                                phase_code, model_code)
        self.info = self._plan.info
        self.geometry = geometry
        self.wind = None if flow[0] is None else flow[0].copy()
        self.frame_rate = float(frame_rate)
        self.boiling = float(boiling)
        self.exposure = expo[0]
        self.exposure_subframes = int(self.info["exposure_subframes"])
        self.layers = self._plan.flow_layers() if flow[0] is not None else []
        self._temporal_error = None
        self.blur_info = self._plan.blur_info
        self.blur = {v: k for k, v in BLURS.items()}[self.blur_info["blur"]]
        _LIVE.add(self)

    def close(self):
        """Stop the simulator's live :meth:`frames` streams, then release the plan.

        Safe from any thread and more than once. Later calls (and a stream's next
        frame) raise :class:`turb.InvalidArgumentError` (a ValueError).
        """
        with self._close_lock:
            streams = list(self._streams)
            for st in streams:
                st._shutdown(closed_by_simulator=True)
            plan, self._plan = self._plan, None
            if plan is not None:
                if any(st._thread is threading.current_thread() for st in streams):
                    # garbage collection ran this from a stream's own worker: the binding's
                    # close waits for that stream to return, so it must wait elsewhere
                    threading.Thread(target=plan.close, daemon=True, name="turb-close").start()
                else:
                    plan.close()
            _LIVE.discard(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _check_channels(self, f):
        if self.wavelengths is not None and f.shape[2] != len(self.wavelengths):
            raise ValueError(f"image has {f.shape[2]} channel(s): the simulator's wavelengths give "
                             f"{len(self.wavelengths)} (one per channel)")

    def _live(self):
        plan = self._plan
        if plan is None:
            raise InvalidArgumentError("Simulator is closed: create a new one", _turb.STATUS["ERR_INVALID_ARG"])
        return plan

    @property
    def sigma_px(self):
        return self.info["sigma_px"]

    def plan_report(self):
        """What the planner chose and why.

        Returns
        -------
        str
            Grids, spectral splits, the calibrated tier, the predicted and the measured
            error (one line).
        """
        return self._live().report()

    def last_blur_basis(self) -> dict:
        """How ``blur="random"`` convolved the last frame rendered (docs/blur.md, "Convolution by a
        PSF basis").

        Returns
        -------
        dict
            ``convolution``: ``"basis"``, ``"tiles"`` or ``"direct"``; ``basis_functions``: B, the basis PSFs
            beyond the patches' average (-1: the direct sum); ``basis_error``: the bound, the
            largest patch PSF's l1 residual (each output pixel is within it times max|image| of
            the direct sum). Under concurrent renders, one of the last frames'.

        Raises
        ------
        ValueError
            If the plan's blur is not ``"random"``.
        """
        if self.blur != "random":
            raise ValueError(f'last_blur_basis: the plan\'s blur is "{self.blur}", not "random"')
        ri = self._live().blur_info["random"]
        b = int(ri["basis_functions"])
        return {"convolution": ri["last_convolution"], "basis_functions": b,
                "basis_error": float(ri["basis_error"])}

    def blur_psfs(self, index: int, seed: int | None = None, *, raw_phase: bool = False,
                  phases: bool = False, reference: bool = False) -> dict:
        """The random blur's PSFs (and pupil phases) of frame ``index`` (``blur="random"`` only).

        Parameters
        ----------
        index : int
            Frame index, >= 0 (the PSFs :meth:`render` uses for that frame).
        seed : int, optional
            Overrides the simulator's seed.
        raw_phase : bool, optional
            Return the phases before piston and Z-tilt removal (default: after, as the PSFs use).
        phases : bool, optional
            Also return the phases (default False).
        reference : bool, optional
            Return the host's double-precision PSFs and phases, the reference of the float32 ones
            that the device makes and :meth:`render` uses (default False: those).

        Returns
        -------
        dict
            ``psfs`` float32 (py, px, M, M), each summing to 1, tap ``[v, u]`` at offset
            ``(v - M//2, u - M//2)``; ``phases`` float32 (py, px, B, B) [rad], 0 outside the
            pupil (if asked); ``pupil`` float32 (B, B) mask.
        """
        seed = self._seed if seed is None else _seed(seed)
        idx = _index(index)
        a, b, c = self._live().blur_random_sample(seed, idx, bool(raw_phase), True, bool(phases), bool(reference))
        out = {"psfs": a, "pupil": c}
        if phases:
            out["phases"] = b
        return out

    def blur_field(self, index: int, seed: int | None = None) -> np.ndarray:
        """The breathing field ``c`` of frame ``index`` (``blur="random", blur_model="field"`` only).

        Parameters
        ----------
        index : int
            Frame index, >= 0 (the field :meth:`render` uses for that frame).
        seed : int, optional
            Overrides the simulator's seed.

        Returns
        -------
        numpy.ndarray
            float32 (height, width): pixel ``x``'s PSF in that frame is ``Kbar + c[x] psi``.
            With an ``exposure`` it is the mean of ``c`` over the frame's sub-frame times
            (the exposed frame's PSF is the mean of theirs).
        """
        seed = self._seed if seed is None else _seed(seed)
        return self._live().blur_field(seed, _index(index))

    @property
    def covariance_error(self):
        return self.info["covariance_error"]

    @property
    def variance_error(self):
        return self.info["variance_error"]

    @property
    def seed(self):
        return self._seed

    def field(self, index, seed=None):
        """Distortion field of frame ``index``.

        Parameters
        ----------
        index : int
            Frame index, >= 0.
        seed : int, optional
            Overrides the simulator's seed.

        Returns
        -------
        ndarray, float32, shape (H, W, 2)
            ``[..., 0]``: displacement along x (columns, right positive) in pixels;
            ``[..., 1]``: along y (rows, down positive).
        """
        index = _index(index)
        s = self._seed if seed is None else _seed(seed)
        return self._live().field(s, index)

    def field_at(self, time: float, seed: int | None = None) -> np.ndarray:
        """Frozen flow: the distortion field at a real time (an exposure's sub-frames see these).

        Parameters
        ----------
        time : float
            Time in frames, in [0, 2^52): each layer moved by its shift times ``time``, its
            screens crossfaded at that time. At an integral time it is :meth:`field` to
            float rounding.
        seed : int, optional
            Overrides the simulator's seed.

        Returns
        -------
        ndarray, float32, shape (H, W, 2)
            As :meth:`field`.
        """
        if self.wind is None:
            raise ValueError("field_at needs wind: independent frames have no time between them")
        t = _physics._real("time", time)
        if not (np.isfinite(t) and 0 <= t < 2.0 ** 52):
            raise ValueError(f"time = {t!r} frames: must be finite, in [0, 2^52)")
        s = self._seed if seed is None else _seed(seed)
        return self._live().field_at(s, t)

    def _cl_buffer(self, name, arr, shape):
        """The cl_mem handle of a pyopencl array of float32 `shape` on our context."""
        for attr in ("data", "dtype", "shape", "offset"):
            if not hasattr(arr, attr):
                raise TypeError(f"{name} must be a pyopencl.array.Array, got {type(arr).__name__}")
        if arr.dtype != np.float32:
            raise TypeError(f"{name}: dtype {arr.dtype}, must be float32")
        if tuple(arr.shape) != tuple(shape):
            raise ValueError(f"{name}: shape {tuple(arr.shape)}, must be {tuple(shape)}")
        if arr.offset != 0 or not arr.flags.c_contiguous:
            raise ValueError(f"{name}: must be C-contiguous with offset 0")
        return arr.data.int_ptr

    def field_to(self, out, index, seed=None):
        """Write the field of frame ``index`` into a device array, no host round trip.

        Parameters
        ----------
        out : pyopencl.array.Array
            float32, shape (H, W, 2), on this simulator's context (see
            :meth:`turb.Context.from_pyopencl`).
        index : int
            Frame index, >= 0.
        """
        index = _index(index)
        s = self._seed if seed is None else _seed(seed)
        h, w = self.shape
        self._live().field_cl(s, index, self._cl_buffer("out", out, (h, w, 2)))
        return out

    def render_to(self, image, out, index, method="scatter", seed=None):
        """Render frame ``index`` of a device image into a device array.

        Parameters
        ----------
        image, out : pyopencl.array.Array
            float32, shape (H, W, C), C in 1..16, on this simulator's context;
            ``image`` is not scanned for NaN (device data stays on the device).
        index : int
            Frame index, >= 0.
        method : {"scatter", "gather"}, optional
        """
        warp = _choice("method", method, WARP_METHODS)
        index = _index(index)
        s = self._seed if seed is None else _seed(seed)
        h, w = self.shape
        if len(getattr(image, "shape", ())) != 3:
            raise ValueError("image must have shape (H, W, C)")
        c = image.shape[2]
        src = self._cl_buffer("image", image, (h, w, c))
        dst = self._cl_buffer("out", out, (h, w, c))
        self._live().render_cl(s, index, c, src, warp, dst)
        return out

    def realised_correlation(self, lags, direction="x", dt=None):
        """Correlations the generator realises (exact, from its spectra), in units of σ².

        Parameters
        ----------
        lags : array_like of int
            Steps along ``direction``: lag vectors (l, 0), (0, l) or (l, l).
        direction : {"x", "y", "diag"}
        dt : int, optional
            Frozen flow only: the frame lag. The covariance of frame t at p and frame
            t + dt at p + v, averaged over p and t (:meth:`space_time_correlation`),
            projected on the direction's unit vector u and its normal.

        Returns
        -------
        (c_par, c_perp) : ndarrays
            Parallel and perpendicular correlation at separations r = |v| (Eqs. 24–25);
            compare with ``turb.correlation(r / params.f_theta_d_px, params.rho)``.
            With ``dt``: uᵀCu and u⊥ᵀCu⊥.
        """
        if direction not in _DIRECTIONS:
            raise ValueError(f"direction = {direction!r}: must be one of {_DIRECTIONS}")
        lags = np.asarray(lags)
        if lags.dtype.kind not in "iu":
            raise TypeError(f"lags must be integers, got dtype {lags.dtype}")
        lags = lags.astype(np.int64)
        h, w = self.shape
        lx = lags if direction in ("x", "diag") else np.zeros_like(lags)
        ly = lags if direction in ("y", "diag") else np.zeros_like(lags)
        if np.any(np.abs(lx) >= w) or np.any(np.abs(ly) >= h):
            raise ValueError(f"lags must lie inside the image: |lag_x| < {w}, |lag_y| < {h}")
        if dt is None:
            return self._live().realised_correlation(lx.astype(np.int32), ly.astype(np.int32))
        real, _ = self.space_time_correlation(lx, ly, np.full(lx.shape, _int("dt", dt, -10**9)), theory=False)
        u = {"x": (1.0, 0.0), "y": (0.0, 1.0), "diag": (2**-0.5, 2**-0.5)}[direction]
        u, n = np.array(u), np.array((-u[1], u[0]))
        return np.einsum("i,nij,j->n", u, real, u), np.einsum("i,nij,j->n", n, real, n)


    def realized_correlation(self, lags, direction="x", dt=None):
        """:meth:`realised_correlation` under its 0.2 spelling (kept for earlier callers)."""
        return self.realised_correlation(lags, direction, dt)
    def space_time_correlation(self, lag_x, lag_y, dt, theory=True, realised=True):
        """Space-time covariance of a frozen-flow simulator, in units of σ².

        The covariance of the field at pixel p in frame t and at p + (lag_x, lag_y) in
        frame t + dt, averaged over p and t, as 2x2 tensors (xx, xy; yx, yy).

        Parameters
        ----------
        lag_x, lag_y : array_like of int
            Pixel lags, |lag_x| < width, |lag_y| < height.
        dt : array_like of int
            Frame lags (|dt| <= 1e9), broadcast against the lags.
        theory, realised : bool, optional
            Which outputs to compute.

        Returns
        -------
        (realised, theory) : ndarrays of shape (n, 2, 2) or None
            realised: exact, from the spectra the layers use (the field is linear in the
            noise); theory: Σ_j share_j C_j(v − d_j dt) E_j(dt), the layers' b (Eq. 30)
            moved by their shifts d_j, times the crossfade envelope E_j of their screens.
        """
        if not self.layers:
            raise ValueError("space_time_correlation needs a frozen-flow simulator (wind=...)")
        lx, ly, t = np.broadcast_arrays(*(np.asarray(a) for a in (lag_x, lag_y, dt)))
        for name, a in (("lag_x", lx), ("lag_y", ly), ("dt", t)):
            if a.dtype.kind not in "iu":
                raise TypeError(f"{name} must be integers, got dtype {a.dtype}")
        h, w = self.shape
        if np.any(np.abs(lx) >= w) or np.any(np.abs(ly) >= h):
            raise ValueError(f"lags must lie inside the image: |lag_x| < {w}, |lag_y| < {h}")
        if np.any(np.abs(t) > 10**9):
            raise ValueError("dt must satisfy |dt| <= 1e9 frames")
        r, th = self._live().space_time(lx.ravel().astype(np.int32), ly.ravel().astype(np.int32),
                                        t.ravel().astype(np.int64), bool(realised))
        return (r if realised else None), (th if theory else None)

    @property
    def temporal_error(self) -> float:
        """Largest |realised − theory| of the space-time covariance (units of σ²).

        Over frame lags dt = 1, 2, 4, 8 and lags on the x and y axes and the diagonal
        (|l| <= 16, every 2 px, inside the image) plus, per layer, the lag nearest to its
        shift d_j·dt. Computed on first use (cost grows with the grid). NaN without wind.
        The layered theory is itself a cut of the path (each layer at its centre's speed): its
        own departure from the continuous path, 0.135 at fig10 with 4 layers and 0.032 with 16,
        is not included (docs/frozen_flow.md, "The cut's own error").
        """
        if not self.layers:
            return float("nan")
        if self._temporal_error is None:
            h, w = self.shape
            lx, ly, dts = [], [], []
            for dt in (1, 2, 4, 8):
                for l in range(-16, 17, 2):
                    for vx, vy in ((l, 0), (0, l), (l, l)):
                        if abs(vx) < w and abs(vy) < h:
                            lx.append(vx), ly.append(vy), dts.append(dt)
                for L in self.layers:
                    vx, vy = (int(round(c * dt)) for c in L["shift_px_per_frame"])
                    if abs(vx) < w and abs(vy) < h:
                        lx.append(vx), ly.append(vy), dts.append(dt)
            r, th = self.space_time_correlation(np.array(lx), np.array(ly), np.array(dts))
            self._temporal_error = float(np.max(np.abs(r - th)))
        return self._temporal_error

    def render(self, image, index, method="scatter", seed=None, stages=None):
        """Frame ``index``: the field of that frame applied to ``image`` (Eq. 40).

        Parameters
        ----------
        image : ndarray, shape (H, W) or (H, W, C)
            float32, float64, uint8 or uint16; one field moves all channels (Sec. 7).
        index : int
            Frame index, >= 0.
        method : {"scatter", "gather"}, optional
            ``"scatter"`` (default) is the paper's forward splat; ``"gather"`` a faster
            backward map.
        seed : int, optional
            Overrides the simulator's seed.
        stages : sequence of {"warp", "blur", "sensor"}, optional
            Only these stages of the frame, each with the draws of the full frame (one
            realisation): ``("warp",)`` the tilt only, ``("blur",)`` the image blurred without
            the warp, ``("warp", "blur")`` the frame before the sensor. Default: all.

        Returns
        -------
        ndarray
            Same shape and dtype as ``image`` (integers rounded and clipped).
        """
        warp = _choice("method", method, WARP_METHODS)
        index = _index(index)
        code = _stages(stages)
        s = self._seed if seed is None else _seed(seed)
        f, restore = prepare_image(image, self.shape)
        self._check_channels(f)
        return restore(self._live().render(s, index, f, warp, code))

    def frames(self, image: np.ndarray, count: int, start: int = 0,
               method: str = "scatter") -> "FrameStream":
        """Iterate over frames ``start .. start+count-1`` of ``image``.

        Runs on the C stream (``turb_plan_stream``: two frames in flight, the device
        computes frame i+1 while frame i is delivered) in a worker thread with the GIL
        released, so the caller's work on frame i overlaps the device's on the next.
        Frame ``i`` equals ``render(image, i)`` bit for bit. Leaving the loop early
        (``break``, ``close()``, garbage collection) stops the stream.

        The arguments are checked here, before any device work; the stream starts on
        the first ``next()``. The simulator owns its streams: :meth:`close` (also
        ``with``, and interpreter exit) stops and joins them first, and a stream used
        after that raises :class:`turb.InvalidArgumentError`.

        Parameters
        ----------
        image : ndarray
            As for :meth:`render`.
        count : int
            Number of frames, >= 1, with ``start + count - 1 <= 2**63 - 1``.
        start : int, optional
            First frame index, >= 0.
        method : {"scatter", "gather"}, optional

        Returns
        -------
        FrameStream
            An iterator of ``(index, frame)`` tuples of int and ndarray.
        """
        count = _int("count", count, 1)
        start = _int("start", start, 0)
        if start > INDEX_MAX:
            raise ValueError(f"start = {start}: must be in 0..{INDEX_MAX} (2**63 - 1)")
        if count - 1 > INDEX_MAX - start:
            raise ValueError(f"start = {start}, count = {count}: the last frame start + count - 1 must be <= "
                             f"{INDEX_MAX} (2**63 - 1), i.e. count <= {INDEX_MAX - start + 1} for this start")
        warp = _choice("method", method, WARP_METHODS)
        f, restore = prepare_image(image, self.shape)
        self._check_channels(f)
        self._live()
        return FrameStream(self, f, restore, start, count, warp)

    def __del__(self):
        try:
            self.close()
        except Exception:  # a half-built simulator, or interpreter teardown
            pass

    def __repr__(self):
        return (f"Simulator({self.method}, shape={self.shape}, sigma_px={self.sigma_px:.4g}, "
                f"covariance_error={self.covariance_error:.3g}, blur={self.blur})")


# Simulators alive in this process: closed at interpreter exit (atexit runs before
# the interpreter stops its daemon threads), so no stream thread is frozen inside
# the C library while it waits for the GIL (that aborted with "terminate called").
_LIVE: "weakref.WeakSet[Simulator]" = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    for sim in list(_LIVE):
        try:
            sim.close()
        except Exception:
            pass


_DONE = object()
_POLL = 0.05  # [s] how often blocked waits look at the stop flag


class FrameStream(Iterator[tuple[int, np.ndarray]]):
    """The iterator :meth:`Simulator.frames` returns: one C stream in a worker thread.

    ``close()`` (also on garbage collection and by :meth:`Simulator.close`) stops the
    worker and joins it; ``next()`` after a :meth:`Simulator.close` raises
    :class:`turb.InvalidArgumentError`, after the last frame or ``close()``
    StopIteration. One consumer at a time; ``close()`` may come from any thread.
    """

    def __init__(self, sim: Simulator, image: np.ndarray, restore, start: int, count: int, warp: int):
        self._sim = lambda: sim  # holds the simulator, as the generator it replaces did
        self._args = (sim._seed, start, count, image, warp)
        self._restore = restore
        self._q: queue.Queue = queue.Queue(maxsize=2)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._state = "new"  # new, running, finished, closed (by the user), killed (by Simulator.close)
        sim._streams.add(self)

    def __iter__(self) -> "FrameStream":
        return self

    def _start(self, plan) -> None:
        # The worker must not refer to self: a running thread would keep the stream
        # alive, and dropping the last reference would never stop it.
        q, stop, args = self._q, self._stop, self._args

        def sink(i: int, frame: np.ndarray) -> bool:
            while not stop.is_set():
                try:
                    q.put((i, frame), timeout=_POLL)
                    return True
                except queue.Full:
                    pass
            return False

        def work() -> None:
            try:
                plan.stream(*args, sink)
                item = _DONE
            except BaseException as e:  # delivered to the consumer
                item = e
            while not stop.is_set():
                try:
                    q.put(item, timeout=_POLL)
                    return
                except queue.Full:
                    pass

        self._thread = threading.Thread(target=work, daemon=True, name="turb-frames")
        self._thread.start()

    def _closed_error(self) -> InvalidArgumentError:
        return InvalidArgumentError("frames(): the Simulator was closed; this stream is stopped",
                                    _turb.STATUS["ERR_INVALID_ARG"])

    def __next__(self) -> tuple[int, np.ndarray]:
        with self._lock:
            if self._state == "new":
                sim = self._sim()
                plan = None if sim is None else sim._plan
                if plan is None:
                    self._state = "killed"
                    raise self._closed_error()
                self._start(plan)
                self._state = "running"
        while True:
            state = self._state
            if state == "killed":
                raise self._closed_error()
            if state != "running":
                raise StopIteration
            try:
                item = self._q.get(timeout=_POLL)
            except queue.Empty:
                continue
            if self._state == "killed":  # closed while we waited: no frame after close
                raise self._closed_error()
            if item is _DONE:
                self._shutdown(final_state="finished")
                raise StopIteration
            if isinstance(item, BaseException):
                self._shutdown(final_state="finished")
                raise item
            return item[0], self._restore(item[1])

    def _shutdown(self, closed_by_simulator: bool = False, final_state: str = "closed") -> None:
        """Stop the worker and join it (draining the queue so that it can finish)."""
        with self._lock:
            if self._state in ("new", "running"):
                self._state = "killed" if closed_by_simulator else final_state
            self._stop.set()
            t = self._thread
        if t is not None and t is not threading.current_thread():
            while t.is_alive():
                try:
                    self._q.get_nowait()
                except queue.Empty:
                    t.join(0.01)
        sim = self._sim()
        if sim is not None:
            sim._streams.discard(self)

    def close(self) -> None:
        """Stop the stream (idempotent); later ``next()`` raises StopIteration."""
        self._shutdown()

    def __del__(self):
        try:
            self._shutdown()
        except Exception:
            pass
