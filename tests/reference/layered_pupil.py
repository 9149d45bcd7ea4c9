"""Slow, independent reference for short-exposure PSFs seen through layered turbulence
(numpy, float64; geometric optics). Nothing here calls libturb.

Physics, all in the pupil plane of a camera looking at sources at range L:
- The path [0, L] (z from the camera) is cut into `n_layers` segments of equal length
  (`cut="length"`, the default; `cut="weight"`: equal shares of the spherical-wave weight w, the
  cut libturb's random blur uses for its own layers, so that its patch PSFs can be checked against
  this reference on the same layers). Segment
  j gets one thin screen whose pupil-plane Fried parameter is r0_j, with
  r0_j^{-5/3} = 0.423 k^2 w_j and w_j = int_j Cn^2(z) (1 - z/L)^{5/3} dz, the spherical-wave
  weight of r0 (docs/geometry.md: a source at range L, footprint D (1 - z/L)). So the layers'
  r0 add up to the scene's r0 exactly.
- The ray from pupil point x to the source at angle theta crosses the layer at
  (1 - z/L) x + z theta. In pupil units (divide by the footprint scale 1 - z/L) the layer is
  read at x + t_j L theta with t_j = z_j / (L - z_j). t_j is the moment that makes the point
  phase structure function of the layered model sum_j 6.88 r0_j^{-5/3} (t_j L theta)^{5/3}
  equal 2.91 k^2 theta^{5/3} int Cn^2 z^{5/3} dz, i.e. (theta / theta0)^{5/3}:
  t_j^{5/3} = int_j Cn^2 z^{5/3} dz / w_j. The model then has the scene's r0 and theta0.
- Frozen flow: the layer moves by v dt in its own plane, i.e. by v dt (1 + t_j) in pupil units.
- Screens: FFT screens on a periodic grid (side >= 2 pupils and >= the group + 1 pupil) with PSD
  W(f) = c (2 pi)^{-5/3} r0^{-5/3} (f^2 + f0^2)^{-11/6} (f in cycles/m, f0 = 1/(2 pi L0):
  the von Karman form (kappa^2 + kappa0^2)^{-11/6}, kappa0 = 1/L0, as the library's docs), with
  c = 6.88/(4 pi I), I = int_0^inf x^{-8/3} (1 - J0(x)) dx. The cells within 16 of k = 0 get
  their cell's mean power; those within 2 of k = 0 are explicit modes at the cell's power-weighted
  rms frequency; 10 levels of 3 x 3 subharmonics (Lane et al. 1992) fill the k = 0 cell, treated
  the same way. Kolmogorov's D(r) keeps ~(r / (n 3^p))^{1/3} of its value in the innermost cell
  left out, so 3 levels leave a 15-25 % deficit at lags of a pupil; with 10 levels the exact
  structure function of the draws (`screen_structure_function`) is within 1 % of
  6.88 (r/r0)^{5/3} from 4 samples to a quarter of the side (0.93 / 0.98 at 1 / 2 samples,
  where the power beyond Nyquist is missing). L0 = inf gives Kolmogorov.
- Footprint offsets are rounded to whole pupil samples (error <= dx/2 per layer).
  Footprints of one layer that come within 3 pupil diameters of each other (centre to
  centre), over all directions and frames, share one screen drawn over their bounding box;
  groups farther apart get independent screens. That neglects the covariance of the phase
  over pupils >= 3 D apart (piston and tilt aside it is small; the statistics here are
  piston and tilt free).
- PSF of a source direction: |FFT(pupil field)|^2 on an N x N grid with N dx = os lambda f /
  pitch, i.e. samples 1 / os pixel apart (Fraunhofer). A pixel-wide source is the average of
  n_sub x n_sub sub-pixel directions, each with its own footprints and its own sub-pixel
  shift (a linear phase ramp over the pupil, exact). The pixel-grid PSF is then the M x M
  band-limited one (M = N / os), the inverse DFT of the OTF at nu = k / M, |k| <= M / 2, which
  is the convention of the library's random PSFs.
- Tilt removal: by the centroid (G-tilt), the circular centroid of the M x M PSF from the
  phase of its first Fourier harmonic, undone by a Fourier shift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, special

# D(r) = 6.88 (r / r0)^{5/3}: 6.88 = 2 [(24/5) Gamma(6/5)]^{5/6}
K688 = 2 * ((24 / 5) * math.gamma(6 / 5)) ** (5 / 6)
# I = int_0^inf x^{-8/3} (1 - J0(x)) dx = -2^{-8/3} Gamma(-5/6) / Gamma(11/6) (Mellin transform)
I_J0 = -2 ** (-8 / 3) * math.gamma(-5 / 6) / math.gamma(11 / 6)
# the phase PSD constant in rad/m: Phi(kappa) = C_PHI r0^{-5/3} kappa^{-11/3}, since
# D = 4 pi int Phi (1 - J0(kappa r)) kappa d kappa = 4 pi C_PHI I r^{5/3} r0^{-5/3}
C_PHI = K688 / (4 * math.pi * I_J0)
# 0.423 = 2.914 / 6.88 with 2.914 = 8 pi^2 A I, A = Gamma(8/3) sin(pi/3) / (4 pi^2)
A_CN2 = math.gamma(8 / 3) * math.sin(math.pi / 3) / (4 * math.pi ** 2)
K2914 = 8 * math.pi ** 2 * A_CN2 * I_J0
K0423 = K2914 / K688
NOLL_3 = 0.134  # Noll (1976), Table IV: piston and tilt removed, Delta_3 = 0.134 (D/r0)^{5/3}


@dataclass
class Scene:
    """The camera and the path. cn2: a constant [m^-2/3] or a callable of z from the camera [m]."""
    wavelength: float
    aperture: float        # D [m]
    focal_length: float    # f [m]
    pixel_pitch: float     # [m]
    distance: float        # L [m]
    cn2: object
    outer_scale: float = math.inf
    n_layers: int = 12
    cut: str = "length"    # "length": equal-length segments; "weight": equal shares of w
    oversample: int = 3    # PSF samples per pixel
    fft: int = 192         # N: pupil-field FFT side
    layers: dict = field(init=False)

    def __post_init__(self):
        if self.fft % self.oversample:
            raise ValueError("fft must be a multiple of oversample")
        self.k = 2 * math.pi / self.wavelength
        self.dx = self.oversample * self.wavelength * self.focal_length / (self.pixel_pitch * self.fft)
        if self.fft * self.dx < 2 * self.aperture:
            raise ValueError("the FFT grid must hold twice the pupil (raise oversample or fft)")
        self.M = self.fft // self.oversample
        self.B = int(math.ceil(self.aperture / self.dx)) + 1
        c = (np.arange(self.B) - (self.B - 1) / 2) * self.dx
        X, Y = np.meshgrid(c, c)
        self.pupil = (X ** 2 + Y ** 2 <= (self.aperture / 2) ** 2).astype(np.float64)
        self.xy = (X, Y)
        if self.cut not in ("length", "weight"):
            raise ValueError(f"cut = {self.cut!r}: must be 'length' or 'weight'")
        self.layers = cut_path(self.cn2, self.distance, self.n_layers, self.cut)
        with np.errstate(divide="ignore"):  # Cn^2 = 0: r0 = theta0 = inf
            self.r0_layers = (K0423 * self.k ** 2 * self.layers["w"]) ** (-3 / 5)
            self.r0 = (K0423 * self.k ** 2 * self.layers["w"].sum()) ** (-3 / 5)
            self.theta0 = (K2914 * self.k ** 2 * self.layers["m53"].sum()) ** (-3 / 5)

    @property
    def px_angle(self):
        return self.pixel_pitch / self.focal_length


def _cn2(cn2):
    return cn2 if callable(cn2) else (lambda z, c=float(cn2): c)


def cut_path(cn2, L, n, cut="length"):
    """Segments of [0, L]: equal lengths (cut="length") or equal shares of w (cut="weight", edges
    by bisection on the cumulative w); per segment w = int Cn^2 (1 - z/L)^{5/3} dz,
    m53 = int Cn^2 z^{5/3} dz, t = (m53 / w)^{3/5}, and z = L t / (1 + t)."""
    f = _cn2(cn2)

    def w_of(a, b):
        return integrate.quad(lambda z: f(z) * (1 - z / L) ** (5 / 3), a, b, epsabs=0, epsrel=1e-12)[0]

    if cut == "weight":
        total, edges = w_of(0, L), [0.0]
        for j in range(1, n):
            lo, hi = edges[-1], L
            for _ in range(60):  # bisection: the cumulative w is increasing
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if w_of(0, mid) < total * j / n else (lo, mid)
            edges.append(0.5 * (lo + hi))
        edges = np.array(edges + [L])
    else:
        edges = np.linspace(0, L, n + 1)
    w = np.array([w_of(a, b) for a, b in zip(edges[:-1], edges[1:])])
    m53 = np.array([integrate.quad(lambda z: f(z) * z ** (5 / 3), a, b, epsabs=0, epsrel=1e-12)[0]
                    for a, b in zip(edges[:-1], edges[1:])])
    keep = w > 0
    t = np.where(keep, (m53 / np.where(keep, w, 1)) ** (3 / 5) / L, 0.0)
    return {"edges": edges, "w": w, "m53": m53, "t": t, "z": L * t / (1 + t)}


def psd(f, r0, L0=math.inf):
    """Phase PSD W(f) [rad^2 m^2] at f [cycles/m]: W d^2f = Phi d^2kappa, kappa = 2 pi f."""
    kap2 = (2 * math.pi) ** 2 * f ** 2 + (0.0 if math.isinf(L0) else L0 ** -2)
    with np.errstate(divide="ignore"):
        return (2 * math.pi) ** 2 * C_PHI * r0 ** (-5 / 3) * kap2 ** (-11 / 6)


_MODES = {}
CELL_NEAR, CELL_MEAN, CELL_SUB = 2, 16, 8


def _cell_mode(fx, fy, dfx, dfy, r0, L0):
    """One explicit mode for the cell of sides dfx, dfy centred at (fx, fy): its power
    P = int W d^2f and its frequency (sign(fx) <fx^2>^{1/2}, sign(fy) <fy^2>^{1/2}), <.> the
    W-weighted cell mean (mid-point rule, CELL_SUB^2 points). So the mode has the cell's variance and,
    at lags r << 1 / f, its structure function sum P (2 pi f.r)^2 along either axis; a mode at
    the cell centre misplaces the power of the steep f^{-11/3} by tens of per cent at the
    cells next to k = 0."""
    u = (np.arange(CELL_SUB) + 0.5) / CELL_SUB - 0.5
    gx, gy = np.meshgrid(fx + u * dfx, fy + u * dfy)
    w = psd(np.hypot(gx, gy), r0, L0)
    P = float(w.mean()) * dfx * dfy
    ex = math.copysign(math.sqrt(float((w * gx ** 2).sum() / w.sum())), fx if fx else 1.0)
    ey = math.copysign(math.sqrt(float((w * gy ** 2).sum() / w.sum())), fy if fy else 1.0)
    return ex, ey, P


def _modes(ny, nx, dx, r0, L0, subharmonics):
    """The screen's power per FFT cell (W dfx dfy at the cell centre; k = 0 left out), and explicit
    modes (fx, fy, power) for the cells within CELL_NEAR of k = 0 (taken out of the FFT) and for
    `subharmonics` levels of 3 x 3 cells of side df / 3^p around k = 0 (Lane et al. 1992)."""
    key = (ny, nx, dx, r0, L0, subharmonics)
    if key in _MODES:
        return _MODES[key]
    fy = np.fft.fftfreq(ny, dx)
    fx = np.fft.fftfreq(nx, dx)
    dfx, dfy = 1 / (nx * dx), 1 / (ny * dx)
    a2 = psd(np.hypot(fx[None, :], fy[:, None]), r0, L0) * dfx * dfy
    a2[0, 0] = 0.0
    # within CELL_MEAN cells of k = 0 the mid-point value of the convex f^{-11/3} underestimates
    # the cell's power by ~0.7 / i^2: there each cell gets its mean power
    u = (np.arange(CELL_SUB) + 0.5) / CELL_SUB - 0.5
    ix = np.arange(-min(CELL_MEAN, nx // 2 - 1), min(CELL_MEAN, nx // 2 - 1) + 1)
    iy = np.arange(-min(CELL_MEAN, ny // 2 - 1), min(CELL_MEAN, ny // 2 - 1) + 1)
    gx = (ix[None, :, None, None] + u[None, None, None, :]) * dfx
    gy = (iy[:, None, None, None] + u[None, None, :, None]) * dfy
    with np.errstate(divide="ignore"):
        cell = psd(np.hypot(gx, gy), r0, L0).mean((2, 3)) * dfx * dfy
    a2[np.ix_(iy % ny, ix % nx)] = cell
    a2[0, 0] = 0.0
    sub = []
    for i in range(-CELL_NEAR, CELL_NEAR + 1):
        for j in range(-CELL_NEAR, CELL_NEAR + 1):
            if i or j:
                a2[j % ny, i % nx] = 0.0
                sub.append(_cell_mode(i * dfx, j * dfy, dfx, dfy, r0, L0))
    for p in range(1, subharmonics + 1):
        s = 3.0 ** -p
        for i in (-1, 0, 1):
            for j in (-1, 0, 1):
                if i or j:
                    sub.append(_cell_mode(i * dfx * s, j * dfy * s, dfx * s, dfy * s, r0, L0))
    out = (fx, fy, a2, np.array(sub).reshape(-1, 3))
    if nx * ny <= 1 << 20:
        _MODES[key] = out
    return out


def screen_pair(rng, ny, nx, dx, r0, L0=math.inf, subharmonics=10):
    """Two independent real phase screens [rad] on ny x nx samples dx apart: the real and
    imaginary parts of psi(x) = sum_f c_f exp(2 pi i f.x), c_f complex normal with
    E|c_f|^2 = 2 W(f) df^2, so that each part has E[phi(x+r) - phi(x)]^2 =
    sum_f 2 W df^2 (1 - cos 2 pi f.r) and the two parts are uncorrelated."""
    fx, fy, a2, g = _modes(ny, nx, dx, r0, L0, subharmonics)
    c = (rng.standard_normal((ny, nx)) + 1j * rng.standard_normal((ny, nx))) * np.sqrt(a2)
    psi = np.fft.ifft2(c) * (nx * ny)
    if len(g):
        cc = (rng.standard_normal(len(g)) + 1j * rng.standard_normal(len(g))) * np.sqrt(g[:, 2])
        ey = np.exp(2j * math.pi * np.outer(np.arange(ny) * dx, g[:, 1]))  # (ny, S)
        ex = np.exp(2j * math.pi * np.outer(g[:, 0], np.arange(nx) * dx))  # (S, nx)
        psi += ey @ (cc[:, None] * ex)
    return psi.real, psi.imag


def screen(rng, ny, nx, dx, r0, L0=math.inf, subharmonics=10):
    """One real phase screen (the real part of `screen_pair`)."""
    return screen_pair(rng, ny, nx, dx, r0, L0, subharmonics)[0]


def screen_structure_function(r, ny, nx, dx, r0, L0=math.inf, subharmonics=10, axis="x"):
    """The exact structure function E[(phi(x + r) - phi(x))^2] of `screen`'s draws along an axis:
    sum over the modes of 2 W df^2 (1 - cos 2 pi f.r)."""
    fx, fy, a2, g = _modes(ny, nx, dx, r0, L0, subharmonics)
    out = []
    for rr in np.atleast_1d(r):
        ph = fx[None, :] * rr if axis == "x" else fy[:, None] * rr
        d = 2 * np.sum(a2 * (1 - np.cos(2 * math.pi * ph)))
        gg = g[:, 0] if axis == "x" else g[:, 1]
        d += 2 * np.sum(g[:, 2] * (1 - np.cos(2 * math.pi * gg * rr)))
        out.append(d)
    return np.array(out)


def _fft_size(n):
    """The smallest 2^a 3^b >= n."""
    best = 1 << int(math.ceil(math.log2(max(n, 1))))
    p3 = 1
    while p3 < best:
        m = p3
        while m < n:
            m *= 2
        best = min(best, m)
        p3 *= 3
    return best


def _groups(orig, reach):
    """Connected groups of footprint origins (n, 2) closer than `reach` (max-norm)."""
    n = len(orig)
    lab = -np.ones(n, int)
    g = 0
    for s in range(n):
        if lab[s] >= 0:
            continue
        lab[s] = g
        stack = [s]
        while stack:
            i = stack.pop()
            near = np.nonzero((np.abs(orig - orig[i]).max(1) < reach) & (lab < 0))[0]
            lab[near] = g
            stack.extend(near.tolist())
        g += 1
    return lab


def pupil_phases(scene: Scene, theta_px, rng, shifts_m=None):
    """Phase [rad] over the pupil samples for every direction and frame.

    theta_px: (n, 2) directions (x, y) in pixels from the optical axis.
    shifts_m: (F, 2) frozen-flow displacement (x, y) of every layer in its own plane [m] per
    frame (v t dt), or (F, n_layers, 2), one per layer of scene.layers (a wind profile:
    profile_shifts); default one frame, no shift. Returns (F, n, B, B)."""
    theta = np.asarray(theta_px, np.float64) * scene.px_angle
    shifts = np.zeros((1, 2)) if shifts_m is None else np.asarray(shifts_m, np.float64)
    if shifts.ndim == 2:
        shifts = np.repeat(shifts[:, None, :], len(scene.layers["t"]), 1)
    if shifts.ndim != 3 or shifts.shape[1:] != (len(scene.layers["t"]), 2):
        raise ValueError(f"shifts_m must be (F, 2) or (F, {len(scene.layers['t'])}, 2), got {shifts.shape}")
    F, n, B = len(shifts), len(theta), scene.B
    out = np.zeros((F, n, B, B))
    L, dx = scene.distance, scene.dx
    for j, t in enumerate(scene.layers["t"]):
        if scene.layers["w"][j] <= 0:
            continue
        off = (t * L * theta[None, :, :] + shifts[:, j, None, :] * (1 + t)) / dx  # (F, n, 2) samples
        o = np.rint(off.reshape(-1, 2)).astype(np.int64)
        lab = _groups(o, 3 * B)
        spare = []  # the second screen of a pair, for the next group of the same size
        for g in range(lab.max() + 1):
            sel = np.nonzero(lab == g)[0]
            lo = o[sel].min(0)
            ext = o[sel].max(0) - lo + B
            nx, ny = (_fft_size(max(int(e) + B, 2 * B)) for e in ext)
            if not spare or spare[0] != (ny, nx):
                spare[:] = [(ny, nx), *screen_pair(rng, ny, nx, dx, scene.r0_layers[j], scene.outer_scale)]
            scr = spare.pop()
            if len(spare) == 1:
                spare.clear()
            for i in sel:
                ox, oy = o[i] - lo
                f, d = divmod(i, n)
                out[f, d] += scr[oy:oy + B, ox:ox + B]
    return out * scene.pupil


def profile_shifts(scene: Scene, wind, dt_s, frames):
    """Per-layer frozen-flow displacements (len(frames), n_layers, 2) [m] for pupil_phases: layer
    j moves with the wind at its distance z_j (the samples (xi, vx, vy) of a wind profile,
    linearly interpolated in xi = z/L and constant beyond the ends, as libturb reads them)."""
    w = np.asarray(wind, np.float64)
    if w.ndim != 2 or w.shape[1] != 3:
        raise ValueError(f"wind must be (n, 3) samples (xi, vx, vy), got shape {w.shape}")
    xi = scene.layers["z"] / scene.distance
    v = np.stack([np.interp(xi, w[:, 0], w[:, 1]), np.interp(xi, w[:, 0], w[:, 2])], 1)  # (n_layers, 2)
    return np.asarray(frames, np.float64)[:, None, None] * dt_s * v[None]


def os_psf(scene: Scene, phase, shift_px=(0.0, 0.0)):
    """|FFT(P exp(i phase))|^2 on N x N samples 1/os px apart, centred at N/2, shifted by
    shift_px (x, y) through a pupil phase ramp; sums to 1."""
    N, B = scene.fft, scene.B
    ramp = np.exp(2j * math.pi * scene.oversample / N *
                  (shift_px[0] * np.arange(B)[None, :] + shift_px[1] * np.arange(B)[:, None]))
    E = np.zeros((N, N), complex)
    E[:B, :B] = scene.pupil * np.exp(1j * phase) * ramp
    I = np.abs(np.fft.fft2(E)) ** 2
    I = np.fft.fftshift(I)
    return I / I.sum()


def pixel_psf_from_os(scene: Scene, I):
    """M x M band-limited pixel PSF (tap [v, u] at offset (v - M/2, u - M/2)) from an os-grid PSF
    centred at N/2: the OTF at nu = k / M, k = -M/2 .. M/2 - 1, then the M x M inverse DFT."""
    N, M = scene.fft, scene.M
    otf = np.fft.fft2(np.fft.ifftshift(I))
    k = np.fft.fftfreq(M, 1 / M).astype(int)
    sub = otf[np.ix_(k % N, k % N)]
    return np.real(np.fft.fftshift(np.fft.ifft2(sub)))


def sub_offsets(n_sub):
    return (np.arange(n_sub) + 0.5) / n_sub - 0.5


def pixel_psfs(scene: Scene, pixels, rng, shifts_m=None, n_sub=2, return_phases=False):
    """Pixel-grid PSFs (F, n, M, M) of pixel-wide sources at `pixels` (n, 2) (x, y) [px]:
    the average of n_sub^2 sub-pixel directions, each with its own footprints. Tilt kept."""
    pixels = np.asarray(pixels, np.float64)
    s = sub_offsets(n_sub)
    sx, sy = np.meshgrid(s, s)
    sub = np.stack([sx.ravel(), sy.ravel()], 1)  # (S, 2)
    dirs = (pixels[:, None, :] + sub[None, :, :]).reshape(-1, 2)
    ph = pupil_phases(scene, dirs, rng, shifts_m)  # (F, n S, B, B)
    F, n, S = ph.shape[0], len(pixels), len(sub)
    out = np.zeros((F, n, scene.M, scene.M))
    for f in range(F):
        for i in range(n):
            I = sum(os_psf(scene, ph[f, i * S + q], sub[q]) for q in range(S)) / S
            out[f, i] = pixel_psf_from_os(scene, I)
    return (out, ph) if return_phases else out


def centroid(psf):
    """Circular centroid (cx, cy) [px, relative to M/2] of M x M PSFs (..., M, M), from the phase
    of the first Fourier harmonic along each axis (exact for a shift of a band-limited PSF)."""
    M = psf.shape[-1]
    u = np.arange(M) - M // 2
    e = np.exp(-2j * math.pi * u / M)
    hx = np.einsum("...vu,u->...", psf, e)
    hy = np.einsum("...vu,v->...", psf, e)
    return -np.angle(hx) * M / (2 * math.pi), -np.angle(hy) * M / (2 * math.pi)


def recentre(psf):
    """Tilt removed: Fourier-shift each PSF by minus its centroid."""
    M = psf.shape[-1]
    cx, cy = centroid(psf)
    k = np.fft.fftfreq(M)
    T = np.fft.fft2(np.fft.ifftshift(psf, axes=(-2, -1)))
    ph = np.exp(2j * math.pi * (cx[..., None, None] * k[None, :] + cy[..., None, None] * k[:, None]))
    return np.real(np.fft.fftshift(np.fft.ifft2(T * ph), axes=(-2, -1)))


def sharpness(psf, radius_px):
    """Energy of a PSF near its centroid: sum PSF(u) exp(-|u - c|^2 / (2 R^2)) / sum PSF,
    R = radius_px (the issue's lambda / (2 r0)); tilt free by construction."""
    p = recentre(np.asarray(psf, np.float64))
    M = p.shape[-1]
    u = np.arange(M) - M // 2
    U, V = np.meshgrid(u, u)
    w = np.exp(-(U ** 2 + V ** 2) / (2 * radius_px ** 2))
    return np.einsum("...vu,vu->...", p, w) / p.sum((-2, -1))


def sharpness_radius(scene: Scene):
    """lambda / (2 r0) in pixels."""
    return scene.wavelength / (2 * scene.r0) / scene.px_angle


def tilt_removed_variance(scene: Scene, phase):
    """Variance over the pupil of the phase with piston and the least-squares plane removed."""
    P = scene.pupil > 0
    X, Y = scene.xy
    A = np.stack([np.ones(P.sum()), X[P], Y[P]], 1)
    ph = phase.reshape(-1, *P.shape)[:, P]
    coef, *_ = np.linalg.lstsq(A, ph.T, rcond=None)
    res = ph.T - A @ coef
    return (res ** 2).mean(0)


def airy(r_px, scene: Scene):
    """Airy pattern [2 J1(x) / x]^2 at r_px pixels, x = pi D r / (lambda f) (peak 1)."""
    x = math.pi * scene.aperture * np.asarray(r_px) * scene.pixel_pitch / (scene.wavelength * scene.focal_length)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(x == 0, 1.0, (2 * special.j1(x) / np.where(x == 0, 1, x)) ** 2)
    return a


def diffraction_otf(nu, scene: Scene):
    """Clear circular aperture OTF at nu [cycles/px]."""
    nc = scene.aperture * scene.pixel_pitch / (scene.wavelength * scene.focal_length)
    x = np.clip(np.abs(nu) / nc, 0, 1)
    return (2 / math.pi) * (np.arccos(x) - x * np.sqrt(1 - x * x))


def long_exposure_otf(nu, scene: Scene):
    """Kolmogorov long exposure x diffraction: exp(-3.44 (r / r0)^{5/3}), r = lambda f nu / pitch."""
    r = scene.wavelength * scene.focal_length * np.abs(nu) / scene.pixel_pitch
    return np.exp(-K688 / 2 * (r / scene.r0) ** (5 / 3)) * diffraction_otf(nu, scene)


# ---- statistics of a sharpness field S[f, realisation, x] -------------------------------

def _pearson(a, b, mean, std):
    za, zb = (a - mean) / std, (b - mean) / std
    return np.mean(za * zb) / np.sqrt(np.mean(za * za) * np.mean(zb * zb))


def corr_vs_separation(S, seps):
    """Correlation of S(x) and S(x + d) pooled over realisations and positions, about the pooled
    mean (S: (..., n) sharpness along a row of pixels 1 px apart, leading axes realisations)."""
    S = np.asarray(S, np.float64).reshape(-1, np.shape(S)[-1])
    m, s = S.mean(), S.std()
    return np.array([_pearson(S[:, : S.shape[1] - d], S[:, d:], m, s) for d in seps])


def corr_vs_frame(S):
    """S: (R, F, n) sharpness per realisation, frame, pixel: correlation of frame 0 with frame i,
    pooled over realisations and pixels, about the pooled mean."""
    S = np.asarray(S, np.float64)
    m, s = S.mean(), S.std()
    return np.array([_pearson(S[:, 0], S[:, i], m, s) for i in range(S.shape[1])])


def corr_vs_lag(S, lags):
    """S: (R, F, n): correlation at frame lags, pooled over realisations, frame pairs and pixels."""
    S = np.asarray(S, np.float64)
    m, s = S.mean(), S.std()
    F = S.shape[1]
    return np.array([_pearson(S[:, : F - l], S[:, l:], m, s) for l in lags])


def jackknife(fn, S):
    """fn(S) and its jackknife standard error over the first axis (independent realisations)."""
    full = np.asarray(fn(S))
    R = len(S)
    leave = np.array([fn(np.delete(S, i, 0)) for i in range(R)])
    err = np.sqrt((R - 1) / R * ((leave - leave.mean(0)) ** 2).sum(0))
    return full, err


# ---- the two regimes of the issue ----------------------------------------------------------

def fig10_scene(**kw):
    """The paper's worked example: lambda 550 nm, f = 0.3 m, f/5.6, 4 um, L = 2 km,
    Cn^2 = 3.6e-13 (Kolmogorov: the library's random blur has no outer scale)."""
    return Scene(wavelength=550e-9, aperture=0.3 / 5.6, focal_length=0.3, pixel_pitch=4e-6,
                 distance=2000.0, cn2=3.6e-13, **kw)


def long_focal_scene(**kw):
    """f = 1 m, f/8, 5 um pixels, L = 1 km, Cn^2 = 1e-14: D/r0 = 3.07, f theta_D = 25 px."""
    kw.setdefault("oversample", 4)
    kw.setdefault("fft", 128)
    return Scene(wavelength=550e-9, aperture=1 / 8, focal_length=1.0, pixel_pitch=5e-6,
                 distance=1000.0, cn2=1e-14, **kw)
