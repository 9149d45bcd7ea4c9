"""Findings of the second adversarial pass on the Python API (issue "Hardening, round 2"):
frame indices that wrap (item 6), non-finite output from large inputs (item 8), and
Params (item 13). Each test reproduces the finding as reported."""

import numpy as np
import pytest

import turb

INT64_MAX = 2**63 - 1


@pytest.fixture(scope="module")
def sim():
    s = turb.Simulator(turb.preset("fig10"), (32, 40), blur="none", measure_error=False, geometry="paper")
    yield s
    s.close()


@pytest.fixture(scope="module")
def sim_mean():
    s = turb.Simulator(turb.preset("fig10"), (32, 40), blur="mean", measure_error=False, geometry="paper")
    yield s
    s.close()


# ---- item 6: indices ---------------------------------------------------------------
def test_frames_whose_last_index_would_wrap_are_refused(sim):
    img = np.zeros((32, 40), np.float32)
    # frames(img, 3, start=2**63 - 2) yielded ...807 and then -2**63
    with pytest.raises(ValueError, match=r"start \+ count - 1 must be <= 9223372036854775807.*count <= 2"):
        sim.frames(img, 3, start=INT64_MAX - 1)
    with pytest.raises(ValueError, match=r"start = 9223372036854775808: must be in 0\.\.9223372036854775807"):
        sim.frames(img, 1, start=INT64_MAX + 1)
    # the last representable frames are served, with their own indices
    got = [i for i, _ in sim.frames(img, 2, start=INT64_MAX - 1)]
    assert got == [INT64_MAX - 1, INT64_MAX]


@pytest.mark.parametrize("call", ["field", "render", "field_index_numpy"])
def test_index_past_int64_is_a_clear_error(sim, call):
    img = np.zeros((32, 40), np.float32)
    bad = INT64_MAX + 1
    with pytest.raises(ValueError, match=r"index = 9223372036854775808: must be in 0\.\.9223372036854775807") as e:
        if call == "field":
            sim.field(bad)
        elif call == "render":
            sim.render(img, bad)
        else:
            sim.field(np.uint64(bad))
    assert len(str(e.value)) < 200  # not the binding's dump of every argument
    assert np.isfinite(sim.field(INT64_MAX)).all()


# ---- item 8: values ------------------------------------------------------------------
@pytest.mark.parametrize("value", [1e37, 1e38, -3e38, 1.5e20])
def test_huge_image_values_are_refused_before_work(sim, sim_mean, value):
    # 1e37 with blur="mean" gave an all-NaN frame, 1e38 with blur="none" Inf
    img = np.full((32, 40, 3), value, np.float32)
    for s in (sim, sim_mean):
        with pytest.raises(ValueError, match=r"\|values\| must be <= 1e\+20"):
            s.render(img, 0)
        with pytest.raises(ValueError, match=r"\|values\| must be <= 1e\+20"):
            s.frames(img, 2)
    with pytest.raises(ValueError, match=r"\|values\| must be <= 1e\+20"):
        turb.warp(img, np.zeros((32, 40, 2), np.float32))


@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_images_at_the_limit_give_finite_frames(sim, sim_mean, method):
    """At |value| = IMAGE_MAX the frames are finite, and (identity of the warp and the
    blur: a constant image stays constant) equal to the constant within float32."""
    v = np.float32(turb._turb.IMAGE_MAX)
    img = np.full((32, 40, 2), v, np.float32)
    img[..., 1] = -v
    for s in (sim, sim_mean):
        out = s.render(img, 5, method=method)
        assert np.isfinite(out).all()
        np.testing.assert_allclose(out[..., 0], v, rtol=1e-4)
        np.testing.assert_allclose(out[..., 1], -v, rtol=1e-4)
    # a checkerboard of +-limit: finite, and bounded by the limit (convex weights)
    img = np.where((np.indices((32, 40)).sum(0) % 2)[..., None] == 0, v, -v).astype(np.float32)
    for s in (sim, sim_mean):
        out = s.render(img, 5, method=method)
        assert np.isfinite(out).all() and np.abs(out).max() <= 1.5 * v


def test_c_refuses_what_python_refuses(sim):
    """The binding without the Python checks: the C library refuses the value itself."""
    img = np.full((32, 40, 1), 1e37, np.float32)
    with pytest.raises(turb.InvalidArgumentError, match="TURB_IMAGE_MAX"):
        sim._plan.render(0, 0, img, 0)


# ---- item 13: Params -------------------------------------------------------------------
KW = dict(distance=1000.0, focal_length=0.3, pixel_pitch=4e-6)


@pytest.mark.parametrize("name", ["cn2", "distance", "focal_length", "pixel_pitch", "wavelength"])
def test_params_required_none_is_refused(name):
    kw = dict(cn2=1e-14, f_number=4, height=2.0, **KW)
    kw[name] = None
    with pytest.raises(TypeError, match=f"{name} must be a real number, got NoneType"):
        turb.Params(**kw)


def test_params_pairs_read_the_scene_values():
    """p.aperture / p.outer_scale read 0.0 while the values lived in aperture_m / outer_scale_m."""
    a = turb.Params(cn2=1e-14, f_number=4, height=2.0, **KW)
    assert a.aperture == a.aperture_m == pytest.approx(0.3 / 4)
    assert a.outer_scale == a.outer_scale_m == pytest.approx(0.4 * 2.0)  # L0 = 0.4 h, Sec. 3.1
    b = turb.Params(cn2=1e-14, aperture=0.05, outer_scale=1.2, **KW)
    assert b.f_number == pytest.approx(0.3 / 0.05)
    assert b.height == pytest.approx(1.2 / 0.4)
    assert b.aperture == 0.05 and b.outer_scale == 1.2
    # what was given is unchanged: as_dict keeps 0 for the one not given, replace still swaps
    assert a.as_dict()["aperture"] == 0.0
    c = a.replace(aperture=0.1)
    assert c.aperture == 0.1 and c.f_number == pytest.approx(3.0)
    with pytest.raises(AttributeError):
        a.aperture_mm


# ---- item 6, the CLI -------------------------------------------------------------------
@pytest.mark.parametrize("argv,flag", [
    (["render", "chart", "-o", "{d}/x.png", "--index", "9223372036854775808"], "--index 9223372036854775808"),
    (["render", "chart", "-o", "{d}/x.png", "--index", "-1"], "--index -1"),
    (["video", "chart", "-o", "{d}/v", "--start", "9223372036854775805", "--frames", "5"],
     "--frames <= 3 for this start"),
    (["video", "chart", "-o", "{d}/v", "--start", "9223372036854775808", "--frames", "1"], "--start"),
])
def test_cli_frame_ranges_are_one_line_errors(tmp_path, capsys, argv, flag):
    """--index 9223372036854775808 dumped a 2.2 KB pybind11 message; --start 2**63 - 3
    --frames 5 wrote frame_-9223372036854775808.png."""
    from turb.cli import main
    rc = main([a.replace("{d}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("turb: error:") and flag in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written
