"""Rigid frozen flow (docs/exposure.md, last section): under boiling = 0 one layer must translate
rigidly. Measured here as the interior rms residual of frame t + 1
against frame t moved by the layer's shift, over the rms of the frame (x component).

The shifts are whole pixels (the wind is chosen so), so the best shift is exactly the
layer's and the moved frame needs no interpolation: the residual is the frames'
non-rigidity alone (the crossfade of the pixel-grid screens after their wrap-limited
life), with no interpolation floor. The target is <= 0.02 at 192^2 and 512^2 for
shifts up to 8 px/frame; it is not met yet (the screens are still crossfaded), so the
target is an expected failure that turns into a pass when rigid frozen flow lands.
"""
import numpy as np
import pytest

import turb

P = turb.preset("fig10")
FR = 30.0


def unit_shift():
    return turb.layers(P, 1, (1.0, 0.0), FR, geometry="paper")[0]["shift"][0]


def residuals(n, d, pairs=24, start=1000):
    """Residual of frame t + 1 against frame t moved by d px along x, for `pairs`
    consecutive t (they span several fine screen lives), interior (margin 2 d + 8)."""
    s = turb.Simulator(P, (n, n), blur="none", wind=(d / unit_shift(), 0.0), frame_rate=FR, layers=1, boiling=0.0,
                       seed=3, measure_error=False, geometry="paper")
    (L,) = s.layers
    assert L["shift_px_per_frame"][0] == pytest.approx(d, abs=1e-9)
    m = 2 * d + 8
    out = []
    a = s.field(start)[..., 0]
    for t in range(start, start + pairs):
        b = s.field(t + 1)[..., 0]
        # frame t + 1 at x + d is frame t at x
        r = b[m:n - m, m + d:n - m + d] - a[m:n - m, m:n - m]
        out.append(np.sqrt(np.mean(r ** 2)) / np.sqrt(np.mean(a[m:n - m, m:n - m] ** 2)))
        a = b
    return np.array(out), L["epoch_frames"]


@pytest.mark.parametrize("n, d", [(192, 4), (192, 8), (512, 4), (512, 8)])
def test_rigidity_measured(n, d):
    """The measurement itself is sound: frames move by the layer's whole-pixel shift
    (inside a screen life the residual is far below that of unrelated frames, sqrt(2))."""
    r, T = residuals(n, d)
    print(f"{n}^2, {d} px/frame, fine screen life {T} frames: residual median {np.median(r):.4f}, max {r.max():.4f}")
    assert np.median(r) < 0.5 and np.all(np.isfinite(r))


@pytest.mark.xfail(strict=True, reason="rigid frozen flow is not built: the pixel-grid screens are crossfaded "
                                       "after a wrap-limited life (docs/exposure.md, 'Rigid frozen flow')")
@pytest.mark.parametrize("n, d", [(192, 4), (192, 8), (512, 4), (512, 8)])
def test_rigidity_target(n, d):
    r, _ = residuals(n, d)
    assert r.max() <= 0.02
