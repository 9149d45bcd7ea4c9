"""Frozen flow on the command line (docs/frozen_flow.md): ``turb video --wind``, ``turb info --wind``,
``turb validate --wind``. Frames are checked against the Python API run independently,
the layers' shifts against v f / (xi (1 - xi) L p F) computed here, and the Monte
Carlo of ``validate --wind`` against the exact realised covariance."""

import json
import os

import numpy as np
import pytest

import turb
from turb import cli
from turb.cli import demo
from turb.chart import test_chart as make_chart
from turb.io.images import read_image, write_image

pytestmark = pytest.mark.slow

H, W = 64, 80
WIND = "0.15,0.05"


@pytest.fixture(scope="module")
def chart_path(tmp_path_factory):
    p = str(tmp_path_factory.mktemp("in") / "chart.exr")
    write_image(p, make_chart(H, W))
    return p


def _run(capsys, *args):
    rc = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _frames(d, n, start=0):
    return [read_image(os.path.join(d, f"frame_{i:06d}.exr")) for i in range(start, start + n)]


def _shift_formula(p, xi, v, fps):
    """Image shift of a layer at xi in px per frame under the default (spherical) geometry:
    v f / (xi L p F) (docs/frozen_flow.md, Speed)."""
    return v * p.focal_length / (xi * p.distance * p.pixel_pitch * fps)


def test_video_without_wind_is_the_independent_frames(tmp_path, capsys, chart_path):
    d = tmp_path / "plain"
    rc, _, err = _run(capsys, "video", chart_path, "-o", d, "--frames", 3, "--seed", 5)
    assert rc == 0, err
    assert sorted(os.listdir(d)) == [f"frame_{i:06d}.exr" for i in range(3)] + ["turb_video.json"]
    img = read_image(chart_path)
    sim = turb.Simulator(turb.preset("fig10"), (H, W), seed=5)  # the API, no flow arguments
    for i, f in enumerate(_frames(d, 3)):
        assert np.array_equal(f, sim.render(img, i))


def test_video_wind_frames_deterministic_resumable_and_moving(tmp_path, capsys, chart_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    common = ["--wind", WIND, "--fps", 30, "--layers", 3, "--seed", 2]
    assert _run(capsys, "video", chart_path, "-o", a, "--frames", 6, *common)[0] == 0
    assert _run(capsys, "video", chart_path, "-o", c, "--frames", 6, *common)[0] == 0
    assert _run(capsys, "video", chart_path, "-o", b, "--frames", 3, *common)[0] == 0
    assert _run(capsys, "video", chart_path, "-o", b, "--frames", 3, "--start", 3, *common)[0] == 0
    fa, fb, fc = _frames(a, 6), _frames(b, 6), _frames(c, 6)
    for x, y, z in zip(fa, fb, fc):
        assert np.array_equal(x, y) and np.array_equal(x, z)
    img = read_image(chart_path)
    p = turb.preset("fig10")
    sim = turb.Simulator(p, (H, W), seed=2, wind=(0.15, 0.05), frame_rate=30.0, layers=3)
    for i in (0, 4):
        assert np.array_equal(fa[i], sim.render(img, i))
    # the wind took effect: consecutive frames are much closer than independent ones
    ind = turb.Simulator(p, (H, W), seed=2)
    step_wind = np.mean(np.abs(fa[1] - fa[0]))
    step_ind = np.mean(np.abs(ind.render(img, 1) - ind.render(img, 0)))
    assert step_wind < 0.6 * step_ind, (step_wind, step_ind)
    side = json.load(open(b / "turb_video.json"))
    assert side["settings"]["fps"] == 30.0 and side["settings"]["layers"] == 3
    assert side["settings"]["wind"] == [[0.0, 0.15, 0.05]]
    assert side["runs"] == [{"first_frame": 0, "frames": 3}, {"first_frame": 3, "frames": 3}]
    assert len(side["flow"]["layers"]) == 3
    for L in side["flow"]["layers"]:
        for k, v in enumerate((0.15, 0.05)):
            assert L["shift_px_per_frame"][k] == pytest.approx(_shift_formula(p, L["xi"], v, 30.0), rel=1e-9)


def test_resume_with_other_settings_is_refused(tmp_path, capsys, chart_path):
    d = tmp_path / "v"
    assert _run(capsys, "video", chart_path, "-o", d, "--frames", 2, "--wind", WIND, "--fps", 30)[0] == 0
    before = sorted(os.listdir(d))
    for extra in (["--wind", "0.3,0", "--fps", 30], ["--wind", WIND, "--fps", 25], [],
                  ["--wind", WIND, "--fps", 30, "--boiling", 1]):
        rc, _, err = _run(capsys, "video", chart_path, "-o", d, "--frames", 2, "--start", 2, *extra)
        assert rc == 2 and "--start 2" in err, err
        assert sorted(os.listdir(d)) == before
    # the same options resume
    assert _run(capsys, "video", chart_path, "-o", d, "--frames", 1, "--start", 2, "--wind", WIND, "--fps", 30)[0] == 0


def test_container_metadata_has_wind_and_fps(tmp_path, capsys, chart_path):
    av = pytest.importorskip("av")
    out = tmp_path / "w.mkv"
    rc, _, err = _run(capsys, "video", chart_path, "-o", out, "--frames", 3, "--wind", WIND, "--fps", 30,
                      "--boiling", 0.5)
    assert rc == 0, err
    plain = tmp_path / "p.mkv"
    assert _run(capsys, "video", chart_path, "-o", plain, "--frames", 2)[0] == 0
    with av.open(str(out)) as c:
        meta = {k.lower(): v for k, v in c.metadata.items()}
        assert c.streams.video[0].average_rate == 30
        n = sum(1 for _ in c.decode(video=0))
    assert n == 3
    comment = json.loads(meta["comment"])
    assert comment["fps"] == 30.0 and comment["wind"] == [[0.0, 0.15, 0.05]] and comment["boiling"] == 0.5
    flow = json.loads(meta["frozen_flow"])
    assert flow["frame_rate"] == 30.0 and flow["n_layers"] == 4
    p = turb.preset("fig10")
    for L in flow["layers"]:
        assert L["shift_px_per_frame"][0] == pytest.approx(_shift_formula(p, L["xi"], 0.15, 30.0), rel=1e-9)
    with av.open(str(plain)) as c:
        meta = {k.lower(): v for k, v in c.metadata.items()}
    assert "frozen_flow" not in meta and "wind" not in json.loads(meta["comment"])


def test_wind_profile_csv(tmp_path, capsys, chart_path):
    csv = tmp_path / "wind.csv"
    csv.write_text("# crosswind reversing along the path\nxi,vx,vy\n0.0, 0.2, 0\n\n0.5, 0.0, 0.1\n1.0,-0.2,0 # far\n")
    d = tmp_path / "v"
    rc, _, err = _run(capsys, "video", chart_path, "-o", d, "--frames", 2, "--wind-profile", csv, "--fps", 20)
    assert rc == 0, err
    side = json.load(open(d / "turb_video.json"))
    assert side["settings"]["wind"] == [[0.0, 0.2, 0.0], [0.5, 0.0, 0.1], [1.0, -0.2, 0.0]]
    xs, vx, vy = (0.0, 0.5, 1.0), (0.2, 0.0, -0.2), (0.0, 0.1, 0.0)
    p = turb.preset("fig10")
    for L in side["flow"]["layers"]:
        want = (np.interp(L["xi"], xs, vx), np.interp(L["xi"], xs, vy))
        assert L["wind"] == pytest.approx(want, abs=1e-12)
        assert L["shift_px_per_frame"][0] == pytest.approx(_shift_formula(p, L["xi"], want[0], 20.0),
                                                           rel=1e-9, abs=1e-12)


def _csv(tmp_path, text):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    return f


@pytest.mark.parametrize("extra, needle", [
    (["--wind", "1"], "--wind '1': expected VX,VY"),
    (["--wind", "1,nan"], "must be finite"),
    (["--wind", "2e6,0"], "|VX| <= 1e+06"),
    (["--wind", "1,0", "--layers", "0"], "--layers 0: must be in 1..16"),
    (["--wind", "1,0", "--layers", "17"], "--layers 17: must be in 1..16"),
    (["--wind", "1,0", "--boiling", "-1"], "--boiling -1.0: the eddy decorrelation rate must be in [0, 1e+12]"),
    (["--wind", "1,0", "--fps", "0"], "--fps 0.0: the frame rate must be in (0, 1000]"),
    (["--wind", "1,0", "--fps", "inf"], "--fps inf"),
    (["--layers", "4"], "--layers and --boiling need a wind"),
    (["--boiling", "1"], "--layers and --boiling need a wind"),
    (["--wind", "1,0", "--method", "paper"], "needs --method exact"),
    (["--wind-profile", "CSV:0,1,0\n0.5,1,0\n0.4,1,0\n"], "line 3: xi = 0.4 must be larger"),
    (["--wind-profile", "CSV:1.5,1,0\n"], "line 1: xi = 1.5 must be in [0, 1]"),
    (["--wind-profile", "CSV:0,1\n"], "line 1: '0,1': expected three numbers"),
    (["--wind-profile", "CSV:# nothing\n"], "no rows"),
    (["--wind-profile", "/nonexistent/w.csv"], "cannot be read"),
])
@pytest.mark.parametrize("out", ["frames", "clip.mkv"])
def test_bad_flow_options_fail_clearly_and_write_nothing(tmp_path, capsys, chart_path, extra, needle, out):
    extra = [str(_csv(tmp_path, e[4:])) if e.startswith("CSV:") else e for e in extra]
    target = tmp_path / "o" / out
    rc, _, err = _run(capsys, "video", chart_path, "-o", target, "--frames", 2, *extra)
    assert rc == 2
    assert needle in err, err
    assert not (tmp_path / "o").exists()


def test_wind_and_profile_are_exclusive(tmp_path, capsys, chart_path):
    with pytest.raises(SystemExit) as e:
        cli.main(["video", chart_path, "-o", str(tmp_path / "o"), "--frames", "1", "--wind", "1,0",
                  "--wind-profile", "x.csv"])
    assert e.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_info_wind_lists_layers(capsys):
    rc, out, err = _run(capsys, "info", "--wind", "0.15,0", "--fps", 25, "--layers", 3, "--json")
    assert rc == 0, err
    d = json.loads(out)
    p = turb.preset("fig10")
    assert len(d["flow"]["layers"]) == 3
    assert sum(L["share"] for L in d["flow"]["layers"]) == pytest.approx(1.0, abs=1e-9)
    for L in d["flow"]["layers"]:
        assert L["shift"][0] == pytest.approx(_shift_formula(p, L["xi"], 0.15, 25.0), rel=1e-9)
    rc, out, _ = _run(capsys, "info", "--wind", "0.15,0")
    assert rc == 0 and out.count("px/frame") == 4
    rc, out, _ = _run(capsys, "info")
    assert rc == 0 and "px/frame" not in out


def test_validate_wind_monte_carlo_agrees_with_realised(tmp_path, capsys):
    png = tmp_path / "plots" / "flow.png"
    rc, out, err = _run(capsys, "validate", "--wind", "0.15,0", "--fps", 25, "--size", 48, "--frames", 40,
                        "-o", tmp_path / "v", "--plot", png)
    assert rc == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "temporal error" in out and "max |z|" in out
    res = json.load(open(tmp_path / "v" / "validate_flow.json"))
    assert res["samples"] == 40 and len(res["flow"]["layers"]) == 4
    z_all = []
    for name, c in res["curves"].items():
        mc, se, real = (np.array(c[k]) for k in ("mc", "se", "realised"))
        dt = np.array(c["dt"])
        assert np.all(se[dt > 0] > 0)
        z_all.append(np.abs(mc - real)[dt > 0] / se[dt > 0])
        # the test has power: the error bars are far smaller than the correlation at dt = 1,
        # so independent frames (B = 0) would be rejected
        j = list(dt).index(1)
        assert np.all(mc[j] / se[j] > 5), (name, mc[j], se[j])
    z = np.concatenate(z_all).ravel()
    # ~90 points, 40 samples (Student t, 39 dof): P(|t| > 5) ~ 1e-5 per point
    assert z.max() < 5.0, z.max()
    assert res["agreement"]["max_abs_z"] >= z.max() - 1e-9
    # the same-pixel points have their own samples per dt: a chi^2 over them with dof = the lags
    a = res["agreement"]
    assert a["dof"] == len(res["curves"]["same pixel"]["dt"])
    assert a["p_xx"] > 1e-4 and a["p_yy"] > 1e-4, a
    # negative control: against the realised covariance of three times the wind, the same
    # Monte Carlo fails
    other = turb.Simulator(turb.preset("fig10"), (48, 48), wind=(0.45, 0.0), frame_rate=25.0)
    same = res["curves"]["same pixel"]
    dt = np.array(same["dt"])
    r2, _ = other.space_time_correlation(np.zeros_like(dt), np.zeros_like(dt), dt, theory=False)
    z2 = (np.array(same["mc"])[:, 0] - r2[:, 0, 0]) / np.array(same["se"])[:, 0]
    # chi^2 over the same-pixel points: > 40 has p < 1e-5 for their ~10 dof
    assert np.sum(z2[dt > 0] ** 2) > 40, z2
    # the exact realised covariance at dt = 0 on the same pixel is the variance, 1 to within its error
    same = res["curves"]["same pixel"]
    assert np.allclose(np.array(same["realised"])[0], 1.0, atol=2e-3)


@pytest.mark.parametrize("args, needle", [
    (["--wind", "1,0", "--size", "8"], "--size 8: must be in 16..4096"),
    (["--wind", "1,0", "--frames", "1"], "--frames 1: the Monte Carlo samples must be in 2..100000"),
    (["--wind", "1,0", "--plot", "p.jpg"], "--plot 'p.jpg': must be a .png path"),
    (["--plot", "p.png"], "--plot is for validate --wind"),
    (["--wind", "1,0", "--layers", "99"], "--layers 99"),
])
def test_validate_bad_options(tmp_path, capsys, args, needle):
    rc, _, err = _run(capsys, "validate", "-o", tmp_path / "v", *args)
    assert rc == 2 and needle in err, err
    assert not (tmp_path / "v").exists()


def test_demo_writes_the_correlated_clip(tmp_path, capsys):
    av = pytest.importorskip("av")
    from PIL import Image
    rc, out, err = _run(capsys, "demo", "-o", tmp_path / "d", "--frames", 2, "--format", "png")
    assert rc == 0, err
    assert "px/frame" in out
    with Image.open(tmp_path / "d" / "preview_wind.gif") as g:
        assert g.n_frames == demo.DEMO_WIND_FRAMES and g.info["duration"] == int(1000 / demo.DEMO_FPS)
    with av.open(str(tmp_path / "d" / "preview_wind.mp4")) as c:
        assert c.streams.video[0].average_rate == demo.DEMO_FPS
        assert sum(1 for _ in c.decode(video=0)) == demo.DEMO_WIND_FRAMES
        assert json.loads(c.metadata["comment"])["wind"] == [[0.0, *demo.DEMO_WIND]]
    # the random-blur clip: the chart's crop under the same wind, the breathing field at fig10
    assert "random blur: field model" in out
    with Image.open(tmp_path / "d" / "preview_random_blur.gif") as g:
        assert g.n_frames == demo.DEMO_WIND_FRAMES and g.size == (demo.DEMO_RANDOM_CROP,) * 2
