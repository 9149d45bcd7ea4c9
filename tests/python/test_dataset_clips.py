"""turb dataset clips: every sample a coherent clip of one frozen-flow scene, each frame its
own member, windows read by name, every frame re-rendered from its manifest row bit for bit;
the neighbour frames correlated as the plan's exact space-time covariance says (and the
frames_per_scene frames not); wind distributions drawn in range and recorded; the exposure;
bad clip, wind and exposure values refused before anything is written."""

import io
import json
import math
import os
import re
import tarfile

import numpy as np
import pytest

import turb
import turb.dataset as td

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

N = 5  # frames per clip
CLIP_CFG = {"images": ["chart"], "size": [32, 28], "samples": 4, "frames_per_scene": 2, "seed": 9,
            "scene": {"preset": "fig10", "cn2": {"loguniform": [2e-15, 2e-14]}},
            "outputs": ["clean", "distorted", "field", "tilt", "blur"], "samples_per_shard": 2,
            "simulator_options": {"blur": "mean"},
            "clip": {"frames": N, "fps": 30,
                     "wind": {"speed": {"uniform": [0.5, 1.5]}, "direction": {"uniform": [0, 360]}}}}


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("clips"))
    res = td.generate(CLIP_CFG, d, workers=0, progress=False)
    assert res["samples"] == 4 and res["shards"] == 2
    return d


def _corrupt_member(path, bad):
    """Rewrite the shard at `path` with member `bad`'s last 8 bytes zeroed (same size)."""
    got, names = _members(path)
    with tarfile.open(path, "w", format=tarfile.USTAR_FORMAT) as tf:
        for n in names:
            data = got[n] if n != bad else got[n][:-8] + bytes(8)
            ti = tarfile.TarInfo(n)
            ti.size = len(data)
            tf.addfile(ti, io.BytesIO(data))


def _members(path):
    with tarfile.open(path) as tf:
        return {ti.name: tf.extractfile(ti).read() for ti in tf}, tf.getnames()


def test_clip_members_and_manifest_rows(clips):
    ds = td.open(clips)
    assert [r["index"] for r in ds.manifest] == [0, 1, 2, 3]
    for shard, ks in (("shard-000000.tar", (0, 1)), ("shard-000001.tar", (2, 3))):
        got, names = _members(os.path.join(clips, "shards", shard))
        want = []
        for k in ks:  # the agreed storage: KEY.clean once, KEY.<output>.<f:05d>.exr per frame, KEY.json
            key = f"{k:09d}"
            want.append(f"{key}.clean.exr")
            for f in range(N):
                want += [f"{key}.{o}.{f:05d}.exr" for o in ("distorted", "field", "tilt", "blur")]
            want.append(f"{key}.json")
        assert names == want
    for r in ds.manifest:
        k = r["index"]
        assert r["clip_frames"] == N and r["clip_t0"] == N * k and r["fps"] == 30.0 and r["exposure"] == 0.0
        assert r["files_distorted"] == [f"{k:09d}.distorted.{f:05d}.exr" for f in range(N)]
        assert r["files_blur"][-1] == f"{k:09d}.blur.{N - 1:05d}.exr" and r["file_distorted"] is None
        assert r["file_clean"] == f"{k:09d}.clean.exr"
        # the drawn wind: speed in [0.5, 1.5], recorded as the vector the Simulator got
        speed = math.hypot(r["wind_x"], r["wind_y"])
        assert 0.5 <= speed <= 1.5
        assert json.loads(r["simulator_options"]) == {"wind": [r["wind_x"], r["wind_y"]], "frame_rate": 30.0,
                                                      "exposure": 0.0, "blur": "mean", "geometry": "spherical"}
        assert r["blur"] == "mean"
        got, _ = _members(os.path.join(clips, "shards", r["shard"]))
        side = json.loads(got[f"{k:09d}.json"])
        for c in ("clip_frames", "clip_t0", "fps", "wind_x", "wind_y", "exposure", "seed", "files_field"):
            assert side[c] == r[c]
        for n, h in zip(r["files_field"], r["sha256s_field"]):
            import hashlib
            assert hashlib.sha256(got[n]).hexdigest() == h
    rows = ds.manifest
    # clips of one scene share its wind; the two scenes' winds differ (direction uniform in 0..360)
    assert (rows[0]["wind_x"], rows[0]["wind_y"]) == (rows[1]["wind_x"], rows[1]["wind_y"])
    assert (rows[0]["wind_x"], rows[0]["wind_y"]) != (rows[2]["wind_x"], rows[2]["wind_y"])


def test_every_frame_reproduces_from_its_manifest_row(clips):
    ctx = turb.Context()
    for s in td.open(clips):
        meta = s["meta"]
        sim = td.simulator_of(meta, context=ctx)
        assert s["distorted"].shape == (N, 32, 28, 3) and s["field"].shape == (N, 32, 28, 2)
        for f in range(N):
            t = meta["clip_t0"] + f  # frame f of the clip is Simulator frame t0 + f
            assert np.array_equal(sim.render(s["clean"], t, method=meta["warp"]), s["distorted"][f])
            assert np.array_equal(sim.field(t), s["field"][f])
            # the components of the same realisation (docs/dataset.md, "Components")
            assert np.array_equal(sim.render(s["clean"], t, method=meta["warp"], stages=("warp",)), s["tilt"][f])
            assert np.array_equal(sim.render(s["clean"], t, method=meta["warp"], stages=("blur",)), s["blur"][f])
        assert not np.array_equal(s["distorted"][0], s["distorted"][1])
        sim.close()


def test_window_read_returns_exactly_those_members(clips, monkeypatch):
    ds = td.open(clips)
    r = ds.manifest[3]
    got, _ = _members(os.path.join(clips, "shards", r["shard"]))
    read = []
    orig = tarfile.TarFile.extractfile

    def spy(self, member):
        read.append(member.name if hasattr(member, "name") else member)
        return orig(self, member)

    monkeypatch.setattr(tarfile.TarFile, "extractfile", spy)
    w = td.read_frames(clips, 3, 1, 4)
    key = f"{3:09d}"
    want = [f"{key}.{o}.{f:05d}.exr" for o in ("distorted", "field", "tilt", "blur") for f in (1, 2, 3)]
    assert sorted(read) == sorted(want)  # only the window's members were read
    assert w["frames"] == [16, 17, 18] and set(w) == {"meta", "frames", "distorted", "field", "tilt", "blur"}
    for o in ("distorted", "field", "tilt", "blur"):
        assert w[o].shape[0] == 3
        for i, f in enumerate((1, 2, 3)):
            assert np.array_equal(w[o][i], td.decode_exr(got[f"{key}.{o}.{f:05d}.exr"]))
    read.clear()
    w = ds.read_frames(3, 4, 5, outputs=["field"])
    assert read == [f"{key}.field.00004.exr"] and set(w) == {"meta", "frames", "field"}


@pytest.mark.parametrize("args, match", [
    ((0, 2, 1), r"frames \[a, b\) = \[2, 1\)"),
    ((0, 0, N + 1), r"0 <= a < b <= 5"),
    ((0, -1, 2), r"0 <= a < b <= 5"),
    ((0, 0.5, 2), r"must be integers"),
    ((7, 0, 1), r"index = 7"),
    ((True, 0, 1), r"index = True"),
])
def test_read_frames_bad_input(clips, args, match):
    with pytest.raises(turb.InvalidArgumentError, match=match):
        td.read_frames(clips, *args)
    with pytest.raises(turb.InvalidArgumentError, match="outputs"):
        td.read_frames(clips, 0, 0, 1, outputs=["clean"])


def test_read_frames_refuses_a_single_frame_dataset(tmp_path):
    cfg = {"images": ["chart"], "size": [32, 32], "samples": 1, "outputs": ["distorted"]}
    td.generate(cfg, str(tmp_path), workers=0, progress=False)
    with pytest.raises(turb.InvalidArgumentError, match="single frames, not clips"):
        td.read_frames(str(tmp_path), 0, 0, 1)


def test_neighbour_frames_correlate_as_frozen_flow_predicts(tmp_path):
    """Monte Carlo against the exact realised covariance: the mean of |u(t+1) - u(t)|^2 / sigma^2
    over pixels and frames of the stored clip fields has the expectation
    2 (tr B(0, 0) - tr B(0, 1)), B the plan's realised space-time covariance
    (sim.space_time_correlation, averaged over p and t). Independent frames would give
    2 tr B(0, 0) ~ 4; the frames_per_scene frames of a single-frame dataset do."""
    # one clip per scene: clips of one scene are consecutive stretches of one moving field, so
    # their spread would understate the standard error of the mean
    cfg = {"images": ["chart"], "size": [64, 64], "samples": 12, "frames_per_scene": 1, "seed": 3,
           "scene": {"preset": "fig10"}, "outputs": ["field"], "clip": {"frames": 6, "fps": 30, "wind": [0.3, 0]}}
    td.generate(cfg, str(tmp_path / "clip"), workers=0, progress=False)
    ds = td.open(str(tmp_path / "clip"))
    F = np.stack([s["field"] for s in ds]).astype(np.float64)  # clip, frame, H, W, 2
    sim = td.simulator_of(ds.manifest[0])
    d1 = ((F[:, 1:] - F[:, :-1]) ** 2).sum(-1).mean(axis=(1, 2, 3)) / sim.sigma_px ** 2  # per clip
    se = d1.std(ddof=1) / math.sqrt(len(d1))
    real, _ = sim.space_time_correlation([0, 0], [0, 0], [0, 1], theory=False)
    want = 2 * (np.trace(real[0]) - np.trace(real[1]))
    indep = 2 * np.trace(real[0])
    assert abs(d1.mean() - want) < 4 * se + 0.01, (d1.mean(), se, want)
    assert indep - d1.mean() > 20 * se  # far from independent frames: the test can fail

    single = dict(cfg, samples=12, frames_per_scene=12)
    del single["clip"]
    td.generate(single, str(tmp_path / "single"), workers=0, progress=False)
    G = np.stack([s["field"] for s in td.open(str(tmp_path / "single"))]).astype(np.float64)
    plain = turb.Simulator(turb.preset("fig10"), (64, 64), seed=3)
    c_par, c_perp = plain.realised_correlation([0])
    dg = ((G[1:] - G[:-1]) ** 2).sum(-1).mean(axis=(1, 2)) / plain.sigma_px ** 2
    se_g = dg.std(ddof=1) / math.sqrt(len(dg))
    # independent: E|u - u'|^2 / sigma^2 = 2 (c_par(0) + c_perp(0))
    assert abs(dg.mean() - 2 * (c_par[0] + c_perp[0])) < 4 * se_g + 0.05, (dg.mean(), se_g)


def test_exposure_in_clips_is_recorded_and_reproduces(tmp_path):
    cfg = {"images": ["chart"], "size": [32, 32], "samples": 2, "seed": 4, "scene": {"preset": "fig10"},
           "outputs": ["clean", "distorted"],
           "clip": {"frames": 3, "fps": 30, "wind": [1.0, 0.0], "exposure": {"uniform": [0.005, 0.02]}}}
    td.generate(cfg, str(tmp_path), workers=0, progress=False)
    for s in td.open(str(tmp_path)):
        m = s["meta"]
        assert 0.005 <= m["exposure"] <= 0.02 and m["exposure_subframes"] > 1
        assert json.loads(m["simulator_options"])["exposure"] == m["exposure"]
        sim = td.simulator_of(m)
        assert sim.exposure == m["exposure"] and sim.exposure_subframes == m["exposure_subframes"]
        inst = turb.Simulator(sim.params, sim.shape, seed=m["seed"], wind=[1.0, 0.0], frame_rate=30)
        for f in range(3):
            t = m["clip_t0"] + f
            assert np.array_equal(sim.render(s["clean"], t), s["distorted"][f])
            assert not np.array_equal(inst.render(s["clean"], t), s["distorted"][f])  # the exposure acts


@pytest.mark.parametrize("wind, check", [
    ({"uniform": [0, 5]}, lambda w: 0 <= w[0] <= 5 and w[1] == 0),  # the docs' old example: speed along +x
    ({"speed": 2.0, "direction": 90}, lambda w: abs(w[0]) < 1e-12 and w[1] == 2.0),
    ({"speed": {"loguniform": [0.1, 1]}, "direction": {"uniform": [90, 180]}},
     lambda w: 0.1 <= math.hypot(*w) <= 1 + 1e-12 and w[0] <= 1e-12 and w[1] >= 0),
])
def test_simulator_options_wind_distribution_is_drawn_per_scene(tmp_path, wind, check):
    cfg = {"images": ["chart"], "size": [32, 32], "samples": 4, "frames_per_scene": 2, "seed": 2,
           "outputs": ["clean", "distorted"], "simulator_options": {"wind": wind}}
    td.generate(cfg, str(tmp_path), workers=0, progress=False)
    winds = []
    for s in td.open(str(tmp_path)):
        w = json.loads(s["meta"]["simulator_options"])["wind"]
        assert check(w), w
        winds.append(tuple(w))
        sim = td.simulator_of(s["meta"])
        assert np.array_equal(sim.render(s["clean"], s["meta"]["index"]), s["distorted"])
    assert winds[0] == winds[1] and winds[2] == winds[3]
    if wind != {"speed": 2.0, "direction": 90}:
        assert winds[0] != winds[2]


def test_rerun_verifies_every_frame_member(clips, tmp_path):
    import shutil
    d = str(tmp_path / "copy")
    shutil.copytree(clips, d)
    res = td.generate(CLIP_CFG, d, workers=0, progress=False)
    assert res["skipped"] == 2 and res["written"] == 0
    path = os.path.join(d, "shards", "shard-000001.tar")
    orig = open(path, "rb").read()
    bad = f"{3:09d}.field.00002.exr"
    _corrupt_member(path, bad)
    res = td.generate(CLIP_CFG, d, workers=0, progress=False)
    assert res["skipped"] == 1 and res["written"] == 1
    assert open(path, "rb").read() == orig


def test_two_workers_give_the_same_bytes(clips, tmp_path):
    d = str(tmp_path / "two")
    td.generate(CLIP_CFG, d, workers=2, progress=False)
    for f in ("shard-000000.tar", "shard-000001.tar"):
        assert open(os.path.join(d, "shards", f), "rb").read() == open(os.path.join(clips, "shards", f), "rb").read()


def test_default_shards_hold_whole_scenes_of_clips():
    raw = {k: v for k, v in CLIP_CFG.items() if k != "samples_per_shard"}
    cfg = td.validate_config(dict(raw, samples=40, size=[256, 256], clip=dict(CLIP_CFG["clip"], frames=30)))
    # 30 frames x (3 + 2 + 3 + 3 channels) x 256^2 x 4 B = 82.5 MiB + the clean 0.75 MiB: one clip per
    # 64 MiB, rounded up to a whole scene of 2 clips
    assert cfg["samples_per_shard"] == 2
    cfg = td.validate_config(dict(raw, samples=40, size=[16, 16], clip=dict(CLIP_CFG["clip"], frames=4)))
    assert cfg["samples_per_shard"] == 2  # 32 KiB per clip: 40 / 16 shards (at least 16), whole scenes


BAD = [
    ({"clip": 5}, "clip"),
    ({"clip": {"frames": 3, "wind": [1, 0], "speed": 2}}, "clip.speed"),
    ({"clip": {"wind": [1, 0]}}, "clip.frames"),
    ({"clip": {"frames": 0, "wind": [1, 0]}}, "clip.frames"),
    ({"clip": {"frames": 100001, "wind": [1, 0]}}, "clip.frames"),
    ({"clip": {"frames": True, "wind": [1, 0]}}, "clip.frames"),
    ({"clip": {"frames": 3.0, "wind": [1, 0]}}, "clip.frames"),
    ({"clip": {"frames": 3}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": [1, 0], "fps": 0}}, "clip.fps"),
    ({"clip": {"frames": 3, "wind": [1, 0], "fps": {"uniform": [10, 2e9]}}}, "clip.fps"),
    ({"clip": {"frames": 3, "wind": [1, 0], "fps": {"uniform": [30, 10]}}}, "clip.fps.uniform"),
    ({"clip": {"frames": 3, "wind": [1, 0, 2]}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": [[0, 1, 0], [1, 2, 0]]}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": [float("nan"), 0]}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": [2e6, 0]}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": {"speed": {"uniform": [-1, 2]}}}}, "clip.wind.speed"),
    ({"clip": {"frames": 3, "wind": {"speed": {"uniform": [0, 2e6]}}}}, "clip.wind.speed"),
    ({"clip": {"frames": 3, "wind": {"speed": 1, "direction": {"uniform": [0, float("inf")]}}}},
     "clip.wind.direction.uniform"),
    ({"clip": {"frames": 3, "wind": {"speed": 1, "angle": 3}}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": {"normal": [0, 1]}}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": "east"}}, "clip.wind"),
    ({"clip": {"frames": 3, "wind": [1, 0], "exposure": -0.01}}, "clip.exposure"),
    ({"clip": {"frames": 3, "wind": [1, 0], "exposure": {"uniform": [0, 2e6]}}}, "clip.exposure"),
    ({"clip": {"frames": 3, "wind": [1, 0], "exposure": "long"}}, "clip.exposure"),
    ({"clip": {"frames": 3, "wind": [1, 0]}, "simulator_options": {"wind": [1, 0]}}, "simulator_options.wind"),
    ({"clip": {"frames": 3, "wind": [1, 0]}, "simulator_options": {"exposure": 0.01}}, "simulator_options.exposure"),
    ({"clip": {"frames": 3, "wind": [1, 0]}, "simulator_options": {"frame_rate": 60}}, "simulator_options.frame_rate"),
    ({"clip": {"frames": 3, "wind": [1, 0]}, "method": "paper"}, "method"),
    # longer than the scene allows: a clip too large for one task, frames past 2^40 exposed
    ({"clip": {"frames": 2000, "wind": [1, 0]}, "size": [512, 512]}, "clip.frames"),
    ({"clip": {"frames": 100000, "wind": [1, 0], "exposure": 1e6}, "size": [16, 16], "samples": 11 * 10**6},
     "clip.frames"),
    ({"simulator_options": {"exposure": 0.01}}, "simulator_options.exposure"),
    ({"simulator_options": {"wind": [1, 0], "exposure": -1}}, "simulator_options.exposure"),
    ({"simulator_options": {"wind": {"uniform": [-1, 5]}}}, "simulator_options.wind.speed"),
    ({"simulator_options": {"wind": {"speed": 1, "direction": "north"}}}, "simulator_options.wind.direction"),
    ({"simulator_options": {"wind": [1, 0, 0, 1]}}, "simulator_options.wind"),
    ({"simulator_options": {"boiling": 2.0}}, "simulator_options.boiling"),
    ({"simulator_options": {"wind": [1, 0]}, "method": "single_grid"}, "simulator_options.wind"),
]


@pytest.mark.parametrize("change, key", BAD)
def test_bad_clip_wind_exposure_named_before_anything_is_written(tmp_path, change, key):
    cfg = {"images": ["chart"], "size": [16, 16], "samples": 2, **change}
    d = tmp_path / "never"
    with pytest.raises(td.DatasetConfigError, match=re.escape(f"dataset config: {key}:")):
        td.generate(cfg, str(d), workers=0, progress=False)
    assert not d.exists()


def test_a_generated_clip_dataset_exports_and_its_frame_checksums_are_checked(clips, tmp_path):
    """turb.dataset.export reads the clips by member name (the agreed storage) and checks each
    frame member against the manifest's sha256s_ lists."""
    import shutil
    res = td.export(clips, str(tmp_path / "pairs"), "pairs")
    assert res["frames"] == 4 * N  # 4 clips of N frames, one pair per frame
    d = str(tmp_path / "copy")
    shutil.copytree(clips, d)
    path = os.path.join(d, "shards", "shard-000000.tar")
    bad = f"{1:09d}.distorted.00003.exr"
    _corrupt_member(path, bad)
    with pytest.raises(turb.TurbIOError, match=re.escape(f"member {bad}: corrupt")):
        td.export(d, str(tmp_path / "pairs2"), "pairs")
