"""turb dataset: samples are pure functions of (seed, k) and reproduce from the manifest
bit for bit through a direct Simulator; the same config gives the same bytes in this
process, on a 2-process dask.distributed LocalCluster, with a worker killed mid-run,
and interrupted by SIGTERM then resumed; bad configs and unwritable or full folders
fail clearly and leave no partial file."""

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import tarfile
import time

import numpy as np
import pytest

import turb
import turb.dataset as td
from turb.dataset.run import _lock
from turb.chart import test_chart as make_chart

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

# The README's example config (docs/dataset.md), split into 4 shards of one scene each.
ISSUE_CFG = {"images": ["chart"], "size": [64, 64], "samples": 12, "frames_per_scene": 3, "seed": 7,
             "scene": {"preset": "fig10", "cn2": {"loguniform": [1e-15, 1e-13]},
                       "distance": {"uniform": [500, 3000]}},
             "outputs": ["clean", "distorted", "field"], "format": "exr"}
CFG = dict(ISSUE_CFG, samples_per_shard=3)


def _shards(d):
    return sorted(f for f in os.listdir(os.path.join(d, "shards")))


def _bytes(path):
    with open(path, "rb") as fh:
        return fh.read()


def _manifest(d):
    import pyarrow.parquet as pq
    return sorted(pq.read_table(os.path.join(d, "manifest.parquet")).to_pylist(), key=lambda r: r["index"])


def _tmp_files(d):
    return [os.path.join(r, f) for r, ds, fs in os.walk(d) for f in fs + ds if f.endswith(".tmp")]


def _assert_same_dataset(a, b):
    assert _shards(a) == _shards(b)
    for f in _shards(a):
        assert _bytes(os.path.join(a, "shards", f)) == _bytes(os.path.join(b, "shards", f)), f
    assert _manifest(a) == _manifest(b)


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """The reference: the config rendered in this process with no Dask at all."""
    d = str(tmp_path_factory.mktemp("ref"))
    res = td.generate(CFG, d, workers=0, progress=False)
    assert res["samples"] == 12 and res["shards"] == 4 and res["written"] == 4
    assert res["timing"]["plans_built"] == 4  # one plan per scene, reused by its 3 frames
    return d


@pytest.fixture(scope="module")
def client():
    """A real dask.distributed LocalCluster with 2 worker processes, 1 thread each."""
    from distributed import Client, LocalCluster
    import logging
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_reproduces_from_manifest_with_a_direct_simulator(ref):
    ds = td.open(ref)
    assert len(ds) == 12
    ctx = turb.Context()
    chart = make_chart(64, 64)
    seen = []
    for s in ds:
        meta = s["meta"]
        seen.append(meta["index"])
        inputs = {k: meta[k] for k in td.PARAM_INPUTS}
        sim = turb.Simulator(turb.Params(**inputs), (meta["image_height"], meta["image_width"]),
                             seed=meta["seed"], tolerance=meta["tolerance"], method=meta["method"],
                             context=ctx)
        assert np.array_equal(s["clean"], chart)  # 64x64 chart drawn directly: no resampling
        assert s["clean"].dtype == s["distorted"].dtype == s["field"].dtype == np.float32
        assert s["field"].shape == (64, 64, 2) and s["distorted"].shape == (64, 64, 3)
        assert np.array_equal(sim.render(s["clean"], meta["index"], method=meta["warp"]), s["distorted"])
        assert np.array_equal(sim.field(meta["index"]), s["field"])
        assert meta["covariance_error"] == sim.covariance_error < meta["tolerance"]
        assert meta["sigma_px"] == sim.sigma_px and meta["f_theta_d_px"] == turb.Params(**inputs).f_theta_d_px
        # the optics of blur and the plan's blur choice travel with the sample
        pp = turb.Params(**inputs)
        assert meta["r0"] == pp.r0 and meta["d_over_r0"] == pp.d_over_r0
        assert meta["isoplanatic_angle"] == pp.isoplanatic_angle and meta["blur"] == sim.blur
        assert 1e-15 <= meta["cn2"] <= 1e-13 and 500 <= meta["distance"] <= 3000
        assert meta["focal_length"] == turb.preset("fig10").focal_length
        assert meta["source"] == "chart" and meta["scene"] == meta["index"] // 3
        assert not np.array_equal(s["distorted"], s["clean"])
    assert seen == list(range(12))
    rows = ds.manifest
    # frames of a scene share its parameters; scenes differ
    for s in range(4):
        assert len({(r["cn2"], r["distance"]) for r in rows[3 * s:3 * s + 3]}) == 1
    assert len({r["cn2"] for r in rows}) == 4
    info = json.load(open(os.path.join(ref, "dataset.json")))
    assert info["complete"] and info["config"]["seed"] == 7
    assert {"turb", "numpy", "dask", "distributed", "pyarrow"} <= set(info["versions"]) and info["date"]
    assert not os.path.exists(os.path.join(ref, ".parts")) and not _tmp_files(ref)


def test_cn2_draws_reuse_the_measured_error_of_their_geometry(tmp_path):
    """Cn^2 alone varies: the geometry (f theta_D, rho, size) is measured once, later
    plans skip the measurement; the manifest's error must still be what a direct
    Simulator (measure_error=True) reports, and the frames the same bits."""
    cfg = dict(CFG, samples=4, frames_per_scene=1, samples_per_shard=4, compression="none",
               scene={"preset": "fig12", "cn2": {"loguniform": [1e-15, 1e-13]}})
    d = str(tmp_path / "cn2")
    timing = td.generate(cfg, d, workers=0, progress=False)["timing"]
    assert timing["plans_built"] == 4 and timing["errors_measured"] <= 1  # 0 if this process saw fig12
    ctx = turb.Context()
    for s in td.open(d):
        m = s["meta"]
        sim = td.simulator_of(m, context=ctx)
        assert m["covariance_error"] == sim.covariance_error and m["variance_error"] == sim.variance_error
        assert np.array_equal(sim.render(s["clean"], m["index"]), s["distorted"])
    assert len({r["cn2"] for r in td.open(d).manifest}) == 4


def test_samples_are_pure_functions_of_seed_and_index(ref, tmp_path):
    """A dataset of the first 6 samples is a prefix of the 12-sample one, byte for byte;
    another seed changes every draw."""
    d = str(tmp_path / "six")
    td.generate(dict(CFG, samples=6), d, workers=0, progress=False)
    assert _shards(d) == _shards(ref)[:2]
    for f in _shards(d):
        assert _bytes(os.path.join(d, "shards", f)) == _bytes(os.path.join(ref, "shards", f))
    assert _manifest(d) == _manifest(ref)[:6]
    other = dict(CFG, seed=8)
    c7 = [td.scene_of(td.validate_config(CFG), s)[0]["cn2"] for s in range(4)]
    c8 = [td.scene_of(td.validate_config(other), s)[0]["cn2"] for s in range(4)]
    assert c7 == [r["cn2"] for r in _manifest(ref)[::3]]
    assert not set(c7) & set(c8)


def test_two_worker_processes_give_the_same_bytes(ref, client, tmp_path):
    d = str(tmp_path / "two")
    res = td.generate(CFG, d, client=client, progress=False)
    assert res["written"] == 4
    _assert_same_dataset(ref, d)


def test_joins_a_running_scheduler_by_address(ref, client, tmp_path):
    """--scheduler ADDRESS: the same bytes from a cluster this run did not start (and
    leaves running)."""
    d = str(tmp_path / "joined")
    res = td.generate(CFG, d, scheduler=client.scheduler.address, progress=False)
    assert res["written"] == 4
    _assert_same_dataset(ref, d)
    assert len(client.scheduler_info()["workers"]) == 2


def test_dask_scheduler_and_worker_clis_then_turb_dataset_scheduler(ref, tmp_path):
    """docs/dataset.md's cluster recipe: `dask scheduler`, `dask worker ADDRESS`, then
    `turb dataset ... --scheduler ADDRESS`."""
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(sched_file)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        t0 = time.time()
        while not sched_file.exists() and time.time() - t0 < 60:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--name", "w", "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        with Client(address, timeout=60) as c:
            c.wait_for_workers(1, timeout=60)
        cfg_path = tmp_path / "cfg.json"
        cfg_path.write_text(json.dumps(CFG))
        d = str(tmp_path / "cluster")
        r = subprocess.run([sys.executable, "-m", "turb", "dataset", str(cfg_path), "-o", d, "--scheduler", address],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert "wrote 12 samples in 4 shards" in r.stdout
        _assert_same_dataset(ref, d)
    finally:
        for p in procs[::-1]:
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_killed_worker_is_retried_without_duplicate_or_missing_sample(ref, client, tmp_path):
    killed = []

    def kill_busy_worker(j, c):
        if killed:
            return
        pids = c.run(os.getpid)
        busy = [w for w, keys in c.processing().items() if keys]
        assert busy, "no worker had a task left to kill"
        os.kill(pids[busy[0]], signal.SIGKILL)
        killed.append(pids[busy[0]])

    d = str(tmp_path / "killed")
    res = td.generate(CFG, d, client=client, progress=False, on_shard=kill_busy_worker)
    assert killed and res["written"] == 4
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    assert [r["index"] for r in _manifest(d)] == list(range(12))
    _assert_same_dataset(ref, d)
    # the nanny restarted the worker: the cluster is whole again
    client.wait_for_workers(2, timeout=60)


def test_resume_after_sigterm(ref, tmp_path):
    """The CLI on a 1-worker LocalCluster is stopped by SIGTERM after its first shard;
    a rerun verifies what is there (a corrupted shard included) and completes it."""
    cfg = dict(CFG, samples=24)  # 8 shards; the first 4 are the reference's
    cfg_path = tmp_path / "cfg.json"
    cfg_path.write_text(json.dumps(cfg))
    d = str(tmp_path / "resumed")
    p = subprocess.Popen([sys.executable, "-m", "turb", "dataset", str(cfg_path), "-o", d, "--workers", "1"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 120:
        if os.path.isdir(os.path.join(d, "shards")) and any(f.endswith(".tar") and not f.startswith(".")
                                                            for f in os.listdir(os.path.join(d, "shards"))):
            break
        if p.poll() is not None:
            break
        time.sleep(0.02)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, (out, err)
    assert "interrupted" in err and "samples/s" in err and "ETA" in err
    present = [f for f in _shards(d) if not f.startswith(".")]
    assert 1 <= len(present) < 8
    assert not _tmp_files(d)
    assert not os.path.exists(os.path.join(d, "manifest.parquet"))
    assert json.load(open(os.path.join(d, "dataset.json")))["complete"] is False
    # every shard present is complete and equals the reference's
    for f in present:
        if f in _shards(ref):
            assert _bytes(os.path.join(d, "shards", f)) == _bytes(os.path.join(ref, "shards", f))
    # corrupt the first shard: the rerun must find it and redo it
    path0 = os.path.join(d, "shards", "shard-000000.tar")
    blob = bytearray(_bytes(path0))
    blob[5000] ^= 0xFF
    open(path0, "wb").write(bytes(blob))
    res = td.generate(cfg_path, d, workers=0, progress=False)
    assert res["skipped"] == len(present) - 1 and res["written"] == 8 - res["skipped"]
    assert [r["index"] for r in _manifest(d)] == list(range(24))
    for f in _shards(ref):
        assert _bytes(os.path.join(d, "shards", f)) == _bytes(os.path.join(ref, "shards", f))
    assert _manifest(d)[:12] == _manifest(ref)
    ctx = turb.Context()
    for s in td.open(d):
        m = s["meta"]
        if m["index"] >= 12 and m["index"] % 3 == 0:
            sim = td.simulator_of(m, context=ctx)
            assert np.array_equal(sim.render(s["clean"], m["index"]), s["distorted"])
    # a third run has nothing to do
    assert td.generate(cfg_path, d, workers=0, progress=False)["skipped"] == 8


def test_shards_readable_by_tarfile_and_webdataset(ref):
    rows = _manifest(ref)
    by_name = {}
    for r in rows:
        for o in ("clean", "distorted", "field", "json"):
            by_name[r[f"file_{o}"]] = r[f"sha256_{o}"]
    names = []
    for f in _shards(ref):
        with tarfile.open(os.path.join(ref, "shards", f)) as tf:
            for ti in tf:
                data = tf.extractfile(ti).read()
                assert hashlib.sha256(data).hexdigest() == by_name[ti.name]
                names.append(ti.name)
    assert sorted(names) == sorted(by_name)
    wds = pytest.importorskip("webdataset")
    urls = [os.path.join(ref, "shards", f) for f in _shards(ref)]
    expect = {s["meta"]["index"]: s for s in td.open(ref)}
    # docs/dataset.md's training-loop pipeline, with numpy standing in for torch
    to_chw = lambda a: np.ascontiguousarray(np.transpose(a, (2, 0, 1)))  # noqa: E731
    ds = (wds.WebDataset(urls, shardshuffle=False)
          .decode(td.wds_decoder)
          .to_tuple("distorted.exr", "clean.exr", "field.exr", "json")
          .map_tuple(to_chw, to_chw, to_chw, lambda m: m["index"]))
    n = 0
    for distorted, clean, field, index in ds:
        e = expect[index]
        assert np.array_equal(distorted, to_chw(e["distorted"])) and np.array_equal(clean, to_chw(e["clean"]))
        assert np.array_equal(field, to_chw(e["field"])) and distorted.dtype == np.float32
        n += 1
    assert n == 12
    batches = list(ds.batched(4))
    assert len(batches) == 3 and batches[0][0].shape == (4, 3, 64, 64)


def test_folder_layout_npy_and_options(tmp_path):
    """npy files in a folder tree, resize of a real image file, image choice per sample."""
    from PIL import Image
    rgb = (make_chart(96, 160) * 255).astype(np.uint8)
    Image.fromarray(rgb).save(tmp_path / "a.png")
    Image.fromarray(rgb[::-1].copy()).save(tmp_path / "b.png")
    cfg = {"images": [str(tmp_path / "*.png")], "size": [48, 40], "samples": 4, "seed": 3,
           "scene": {"preset": "fig11"}, "outputs": ["clean", "distorted"], "format": "npy",
           "layout": "folder", "samples_per_shard": 2, "image_per": "sample", "warp": "gather"}
    d = str(tmp_path / "out")
    res = td.generate(cfg, d, workers=0, progress=False)
    assert res["timing"]["plans_built"] == 1  # constant scene: one plan for everything
    files = sorted(os.listdir(os.path.join(d, "shards", "shard-000001")))
    assert files == ["000000002.clean.npy", "000000002.distorted.npy", "000000002.json",
                     "000000003.clean.npy", "000000003.distorted.npy", "000000003.json"]
    ctx = turb.Context()
    for s in td.open(d):
        m = s["meta"]
        assert "field" not in s and m["file_field"] is None
        assert s["clean"].shape == (48, 40, 3) and m["source"].endswith(".png")
        # the largest centred 48:40 window of the 96x160 file (rows 0..95, columns 40..119),
        # Lanczos-resized by 2: close to the 2x2 box average of that window
        assert m["source_box"] == [0, 40, 96, 80]
        src = np.asarray(Image.open(m["source"]), np.float32)[:, 40:120] / 255
        box = src.reshape(48, 2, 40, 2, 3).mean(axis=(1, 3))
        assert np.mean(np.abs(s["clean"] - box)) < 0.05
        assert np.array_equal(td.simulator_of(m, context=ctx).render(s["clean"], m["index"], method="gather"),
                              s["distorted"])
    assert td.generate(cfg, d, workers=0, progress=False)["skipped"] == 2


def test_simulator_options_pass_through_and_draw_per_scene(tmp_path):
    """Any other Simulator keyword (the way blur/wind will come in): constants and
    distributions, ints kept ints, recorded in the manifest and passed back by
    simulator_of, bits reproduced."""
    cfg = {"images": ["chart"], "size": [64, 64], "samples": 6, "seed": 1, "method": "single_grid",
           "simulator_options": {"refine_sub": {"choice": [2, 4]}, "grid_factor": 3},
           "samples_per_shard": 6}
    d = str(tmp_path / "opts")
    td.generate(cfg, d, workers=0, progress=False)
    ctx = turb.Context()
    subs = set()
    for s in td.open(d):
        m = s["meta"]
        opts = json.loads(m["simulator_options"])
        assert opts["grid_factor"] == 3 and opts["refine_sub"] in (2, 4)
        subs.add(opts["refine_sub"])
        sim = turb.Simulator(td.params_of(m), (64, 64), seed=m["seed"], tolerance=m["tolerance"],
                             method=m["method"], context=ctx, **opts)
        assert np.array_equal(sim.render(s["clean"], m["index"]), s["distorted"])
    assert subs == {2, 4}
    with pytest.raises(td.DatasetConfigError, match="simulator_options.measure_error"):
        td.validate_config(dict(cfg, simulator_options={"measure_error": False}))


def test_random_crop_and_grey_channels(tmp_path):
    """fit=crop takes a window of the file itself (no resampling) at an offset drawn per
    scene; channels=1 is the Rec. 709 luma of that window."""
    from PIL import Image
    rgb = (make_chart(96, 160) * 255).astype(np.uint8)
    Image.fromarray(rgb).save(tmp_path / "a.png")
    cfg = {"images": [str(tmp_path / "a.png")], "size": [32, 48], "samples": 4, "frames_per_scene": 2,
           "seed": 5, "fit": "crop", "channels": 1, "format": "npy", "outputs": ["clean"],
           "samples_per_shard": 4}
    d = str(tmp_path / "crop")
    td.generate(cfg, d, workers=0, progress=False)
    src = rgb.astype(np.float32) / 255
    boxes = []
    for s in td.open(d):
        y0, x0, h, w = s["meta"]["source_box"]
        assert (h, w) == (32, 48) and 0 <= y0 <= 96 - 32 and 0 <= x0 <= 160 - 48
        luma = src[y0:y0 + h, x0:x0 + w] @ np.array([0.2126, 0.7152, 0.0722], np.float32)
        assert s["clean"].shape == (32, 48, 1)
        np.testing.assert_allclose(s["clean"][..., 0], luma, rtol=0, atol=1e-6)
        boxes.append((y0, x0))
    assert boxes[0] == boxes[1] and boxes[2] == boxes[3] and boxes[0] != boxes[2]  # per scene


@pytest.mark.parametrize("change, key", [
    ({"colour": 1}, "colour"),
    ({"images": []}, "images"),
    ({"images": ["/nonexistent/*.png"]}, "images[0]"),
    ({"size": [64]}, "size"),
    ({"size": [0, 64]}, "size"),
    ({"samples": 0}, "samples"),
    ({"samples": 2.5}, "samples"),
    ({"seed": -1}, "seed"),
    ({"frames_per_scene": 0}, "frames_per_scene"),
    ({"format": "jpeg"}, "format"),
    ({"compression": "lzma"}, "compression"),
    ({"samples_per_shard": 0}, "samples_per_shard"),
    ({"outputs": ["clean", "flow"]}, "outputs"),
    ({"method": "fast"}, "method"),
    ({"tolerance": 0}, "tolerance"),
    ({"scene": {"preset": "fig99"}}, "scene.preset"),
    ({"scene": {"preset": "fig10", "cn2": {"normal": [1, 2]}}}, "scene.cn2.normal"),
    ({"scene": {"preset": "fig10", "cn2": {"loguniform": [0, 1e-13]}}}, "scene.cn2.loguniform"),
    ({"scene": {"preset": "fig10", "distance": {"uniform": [3000, 500]}}}, "scene.distance.uniform"),
    ({"scene": {"preset": "fig10", "distance": {"uniform": [-10, 500]}}}, "scene.distance"),
    ({"scene": {"preset": "fig10", "cn2": -1e-14}}, "scene.cn2"),
    ({"scene": {"preset": "fig10", "distance": {"uniform": [500, 1e12]}}}, "scene.distance"),  # f theta_D
    ({"scene": {"preset": "fig10", "wavelength": {"choice": []}}}, "scene.wavelength.choice"),
    ({"scene": {"preset": "fig10", "focal_lenght": 0.3}}, "scene.focal_lenght"),
    ({"scene": {"preset": "fig10", "f_number": 4, "aperture": 0.1}}, "scene.f_number"),
    ({"scene": {"cn2": 1e-14}}, "scene"),  # no preset: the other inputs are missing
    ({"simulator_options": {"wobble": True}}, "simulator_options.wobble"),
])
def test_bad_config_names_the_key_before_any_work(tmp_path, change, key):
    cfg = dict(CFG, **change)
    if key == "scene":
        cfg["scene"] = {"cn2": 1e-14}
    d = tmp_path / "never"
    with pytest.raises(td.DatasetConfigError, match=re.escape(f"dataset config: {key}:")):
        td.generate(cfg, str(d), workers=0, progress=False)
    assert not d.exists()
    assert issubclass(td.DatasetConfigError, turb.InvalidArgumentError)


def test_bad_config_file_and_cli(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"images": ["chart"], ')
    with pytest.raises(td.DatasetConfigError, match="not valid JSON"):
        td.validate_config(bad)
    with pytest.raises(td.DatasetConfigError, match="no such file"):
        td.validate_config(tmp_path / "missing.json")
    toml = tmp_path / "c.toml"
    toml.write_text('images = ["chart"]\nsize = [64, 64]\nsamples = 2\n[scene]\npreset = "fig10"\n'
                    'cn2 = {loguniform = [1e-15, 1e-13]}\n')
    assert td.validate_config(toml)["scene"]["cn2"] == {"loguniform": [1e-15, 1e-13]}
    r = subprocess.run([sys.executable, "-m", "turb", "dataset", str(bad), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not valid JSON" in r.stderr and not (tmp_path / "o").exists()


def test_other_config_in_same_folder_is_refused(ref):
    with pytest.raises(td.DatasetConfigError, match="another config"):
        td.generate(dict(CFG, seed=8), ref, workers=0, progress=False)


def test_missing_dependency_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import raises ImportError
    with pytest.raises(turb.UnsupportedError, match="needs the Python package 'distributed'"):
        td.generate(CFG, str(tmp_path / "o"), workers=1, progress=False)
    assert not (tmp_path / "o").exists()


def test_unwritable_folder(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(turb.TurbIOError, match="cannot be created or written"):
        td.generate(CFG, str(f / "out"), workers=0, progress=False)


def _mount_tmpfs(path, opts):
    os.makedirs(path, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip()})")


def test_full_disk_and_read_only_filesystem(tmp_path):
    small = tmp_path / "small"
    _mount_tmpfs(small, "size=96k")
    try:
        with pytest.raises(turb.TurbIOError, match="disk full"):
            td.generate(CFG, str(small / "out"), workers=0, progress=False)
        assert _shards(str(small / "out")) == []  # nothing half-written: no shard, no temporary
        assert not _tmp_files(str(small))
        assert not os.path.exists(small / "out" / "manifest.parquet")
    finally:
        subprocess.run(["umount", str(small)])
    ro = tmp_path / "ro"
    _mount_tmpfs(ro, "size=1m,ro")
    try:
        with pytest.raises(turb.TurbIOError, match="cannot be created or written"):
            td.generate(CFG, str(ro / "out"), workers=0, progress=False)
    finally:
        subprocess.run(["umount", str(ro)])


def test_second_run_into_a_busy_folder_is_refused(tmp_path):
    d = tmp_path / "busy"
    d.mkdir()
    held = _lock(str(d))
    try:
        with pytest.raises(turb.TurbIOError, match="another turb dataset run"):
            td.generate(CFG, str(d), workers=0, progress=False)
    finally:
        held.close()
    assert not (d / "shards").exists() or _shards(str(d)) == []
