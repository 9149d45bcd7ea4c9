"""blur="random", blur_model="physical" by FFT tiles (blur_convolution="tiles"; libturb/src/imaging/blur_tiles.c,
kernels/blur_tiles.cl; docs/blur.md "Convolution by patch tiles"), a tile per patch or per cell
between 4 patch centres, whichever the cost model finds cheaper. The tiles compute the direct
sum's own operator, so each check is an identity:
- the output against the library's direct sum (blur_convolution="direct") of the same frame, and
  against the numpy float64 direct sum of the frame's own PSFs (tests/reference/
  blur_random_reference.py), to float32 rounding: 1 and 3 channels, non-square, prime sizes,
  the PSF support larger than the image, one patch column, with wind (fig10, long focal), both
  layouts;
- a constant image stays constant (the PSFs sum to 1, the mirror edges);
- frames a pure function of (seed, t) (any order, stream vs render);
- the cost model: "auto" takes the direct sum on small frames (bit for bit) and the tiles at
  fig10 1024^2 with wind; the pooled layout never takes tiles; bad input."""

import numpy as np
import pytest

import turb
from blur_scenes import long_focal, short_path
from reference import blur_random_reference as rref

ROUND = 1e-5  # float32 rounding of the two sums, relative to max|frame| (measured up to ~5e-7)


WIND = dict(wind=(0.5, 0.0), frame_rate=30.0)


@pytest.mark.parametrize("scene,shape,wind,layout", [
    # images about a tile wide: a tile per cell between 4 patch centres (the cost model's choice)
    ("short", (40, 52), False, "cell"),
    ("short", (37, 41), False, "cell"),    # prime sides
    ("short", (9, 160), False, "cell"),    # the 32 px support taller than the image
    ("short", (9, 7), False, "cell"),      # the support far wider than the image; 2 x 2 patches, one cell
    ("fig10", (24, 32), True, "cell"),     # M = 64 > the image, independent keyed patch screens
    ("long_focal", (31, 64), True, "cell"),
    ("fig10", (31, 901), True, "cell"),    # 3 x 58 patches, spacings large against M = 64; a prime width
    # spacings small against M: a tile per patch over its two spacings
    ("short", (96, 97), True, "patch"),    # 7 x 7 patches
    ("fig10", (64, 64), True, "patch"),    # M = 64, 5 x 5 patches
])
def test_tiles_are_the_direct_sum(ctx, scene, shape, wind, layout):
    p = {"short": short_path, "fig10": lambda: turb.preset("fig10"), "long_focal": long_focal}[scene]()
    kw = dict(context=ctx, seed=5, geometry="paper", measure_error=False, **(WIND if wind else {}))
    til = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_convolution="tiles", **kw)
    dct = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_convolution="direct", **kw)
    none = turb.Simulator(p, shape, blur="none", **kw)
    ri = til.blur_info["random"]
    assert ri["layout"] == "patches" and ri["convolution"] == "tiles" and min(ri["tiles_grid"]) >= ri["support"]
    assert f" {layout} tiles of " in til.plan_report()
    assert dct.blur_info["random"]["convolution"] == "direct"
    rng = np.random.default_rng(1)
    for c in (1, 3):
        img = rng.random(shape + (c,)).astype(np.float32)
        got = til.render(img, 2)
        assert til.last_blur_basis()["convolution"] == "tiles"
        direct = dct.render(img, 2)
        want = rref.blur(none.render(img, 2), til.blur_psfs(2)["psfs"], ri["spacing"])
        scale = np.abs(want).max()
        e_dir, e_ref = np.abs(got - direct).max() / scale, np.abs(got - want).max() / scale
        print(scene, shape, c, ri["patches"], "M", ri["support"], "tiles", ri["tiles_grid"],
              "max|tiles - direct| / max", e_dir, "vs numpy", e_ref, "direct vs numpy",
              np.abs(direct - want).max() / scale)
        assert e_dir < ROUND and e_ref < ROUND
        const = np.full(shape + (c,), 0.37, np.float32)
        assert np.abs(til.render(const, 4) - 0.37).max() < 2e-6
    til.close(), dct.close(), none.close()


def test_reproducible(ctx):
    p, shape = turb.preset("fig10"), (40, 48)
    kw = dict(context=ctx, seed=3, geometry="paper", measure_error=False, **WIND)
    sim = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_convolution="tiles", **kw)
    img = np.random.default_rng(4).random(shape + (3,)).astype(np.float32)
    a5 = sim.render(img, 5)
    a2 = sim.render(img, 2)
    assert np.array_equal(sim.render(img, 5), a5)  # any order: frame t a pure function of (seed, t)
    streamed = [f for _, f in sim.frames(img, 4, start=2)]
    assert np.array_equal(streamed[0], a2) and np.array_equal(streamed[3], a5)
    assert not np.array_equal(a2, a5)
    other = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_convolution="tiles", **kw)
    assert np.array_equal(other.render(img, 5), a5)
    sim.close(), other.close()


def test_cost_model_choice(ctx):
    """Small frames (the direct sum's model cost below RB_TILES_MIN_FLOPS): "auto" is the direct
    sum, bit for bit. 384 x 320 RGB with wind (17 x 17 patches, M = 32, 2.8 Gflop direct): the tiles
    (the plan; the frames' equality is the test above). The pooled layout (fig10 without wind): never tiles, and "tiles"
    falls back to the direct sum, reported."""
    p, shape = short_path(), (40, 52)
    img = np.random.default_rng(6).random(shape + (3,)).astype(np.float32)
    a = turb.Simulator(p, shape, context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical")
    b = turb.Simulator(p, shape, context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical", blur_convolution="direct")
    assert a.blur_info["random"]["convolution"] == "direct"
    assert np.array_equal(a.render(img, 1), b.render(img, 1))
    assert a.last_blur_basis()["convolution"] == "direct"
    a.close(), b.close()
    shape = (320, 384)
    kw = dict(context=ctx, seed=2, geometry="paper", measure_error=False, **WIND)  # wind: the patch layout
    big = turb.Simulator(p, shape, blur="random", blur_model="physical", **kw)
    ri = big.blur_info["random"]
    assert ri["layout"] == "patches" and ri["convolution"] == "tiles", big.plan_report()
    assert "patch tiles" in big.plan_report()
    big.close()
    pooled = turb.Simulator(turb.preset("fig10"), (24, 32), context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical",
                            blur_convolution="tiles")
    direct = turb.Simulator(turb.preset("fig10"), (24, 32), context=ctx, seed=2, geometry="paper", blur="random", blur_model="physical")
    ri = pooled.blur_info["random"]
    assert ri["layout"] == "pooled" and ri["convolution"] == "direct" and ri["tiles_grid"] == (0, 0)
    assert "need the patch layout" in pooled.plan_report()
    img = np.random.default_rng(7).random((24, 32, 3)).astype(np.float32)
    assert np.array_equal(pooled.render(img, 1), direct.render(img, 1))
    pooled.close(), direct.close()


def test_bad_input(ctx):
    p = short_path()
    for bad in ("fft", "Tiles", ""):
        with pytest.raises(ValueError, match="blur_convolution"):
            turb.Simulator(p, (16, 16), context=ctx, blur="random", blur_model="physical", blur_convolution=bad)
    # the C check behind the binding (the Python check bypassed)
    from turb import _turb
    d = dict(p._inputs)
    d["cn2_profile"] = None
    for bad in (4, -1):
        with pytest.raises(Exception, match="blur_convolution"):
            _turb.Plan(ctx._ctx, d, 16, 16, 0, 1e-3, 0, 1, 3, False, False, 2, 1, blur_convolution=bad)


@pytest.mark.slow  # clFFT's first build of its kernels (~50 s); the only check of the tiles on clFFT
@pytest.mark.parametrize("scene,shape,layout", [("fig10", (33, 40), "patch"), ("short", (9, 400), "cell")])
def test_clfft(ctx, scene, shape, layout):
    """Both layouts on clFFT (its cost table picks them where FFTW's would differ)."""
    c = turb.Context(fft="clfft")
    p = turb.preset("fig10") if scene == "fig10" else short_path()
    kw = dict(context=c, seed=5, geometry="paper", measure_error=False, **WIND)
    til = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_convolution="tiles", **kw)
    assert f" {layout} tiles of " in til.plan_report()
    dct = turb.Simulator(p, shape, blur="random", blur_model="physical", blur_convolution="direct", **kw)
    img = np.random.default_rng(2).random(shape + (3,)).astype(np.float32)
    got, want = til.render(img, 1), dct.render(img, 1)
    assert til.last_blur_basis()["convolution"] == "tiles"
    print("clFFT max|tiles - direct| / max", np.abs(got - want).max() / np.abs(want).max())
    assert np.abs(got - want).max() < ROUND * np.abs(want).max()
    til.close(), dct.close()
