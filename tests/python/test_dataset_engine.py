"""The dataset engine against a new user's bugs: every option and every source image checked
before any work (and nothing written when refused), a failed start that leaves the folder as
it was (or in a state the corrected rerun takes over), a run whose workers all died stops
with a clear error, the model's valid range, upscaled images that stay in the source's
range, default shards that feed every worker, the training loop's loader with more workers
than shards, the ``__main__`` guard, and the documented manifest columns."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest

import turb
import turb.dataset as td
from turb.chart import test_chart as make_chart

pytest.importorskip("pyarrow")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BASE = {"images": ["chart"], "size": [32, 32], "samples": 4, "seed": 3, "samples_per_shard": 2,
        "outputs": ["clean", "distorted"], "format": "npy"}


@pytest.fixture
def no_device_work(monkeypatch):
    """Any plan or shard rendered during the call fails the test: refusals come first."""
    import turb.dataset.run as run

    def refuse(*a, **k):
        raise AssertionError("device work started before the config was refused")
    monkeypatch.setattr(turb._turb, "Plan", refuse)
    monkeypatch.setattr(run, "render_shard", refuse)


def _bad_images(tmp_path):
    from PIL import Image
    good = tmp_path / "good.png"
    Image.fromarray((make_chart(64, 64) * 255).astype(np.uint8)).save(good)
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(good.read_bytes()[:60])  # a PNG header and a cut-off first chunk
    empty = tmp_path / "empty.jpg"
    empty.write_bytes(b"")
    return str(good), str(corrupt), str(empty)


BAD = [
    # the user's five, in their words: a corrupt PNG among good ones, a 0-byte JPEG,
    # blur "gaussian", wind "north" (and a wind distribution, a scalar wind per scene here)
    ("corrupt", "images[1]", "cannot be decoded"),
    ("empty", "images[0]", "cannot be decoded"),
    ("nan", "images[1]", "NaN"),
    ({"simulator_options": {"blur": "gaussian"}}, "simulator_options.blur", "must be one of"),
    ({"simulator_options": {"wind": "north"}}, "simulator_options.wind", "wind must be"),
    # a wind distribution is a speed (and direction) drawn per scene (clip_checks.py): its
    # values are checked, a negative speed refused
    ({"simulator_options": {"wind": {"uniform": [-1, 5]}}}, "simulator_options.wind.speed", "must be in"),
    # components the blur mode cannot give, sensor values out of range, wavelength counts
    ({"outputs": ["clean", "blur"], "simulator_options": {"blur": "none"}}, "outputs", "needs a blur"),
    ({"simulator_options": {"sensor": {"read_noise": -1.0}}}, "simulator_options.sensor.read_noise", "must be"),
    ({"simulator_options": {"sensor": {"adc_bits": 0}}}, "simulator_options.sensor.adc_bits", "1..24"),
    ({"simulator_options": {"sensor": {"full_well": {"uniform": [-5, 100]}}}},
     "simulator_options.sensor.full_well", "must be"),
    ({"simulator_options": {"wavelengths": [610e-9, 550e-9]}}, "simulator_options.wavelengths", "one per channel"),
    ({"simulator_options": {"wavelengths": [610e-9, 550e-9, 465e-9], "blur": "random"}},
     "simulator_options", "random"),
    ({"simulator_options": {"geometry": "flat"}}, "simulator_options.geometry", "paper"),
    ({"simulator_options": {"grid_factor": -1}}, "simulator_options.grid_factor", ">= 0"),
    ({"simulator_options": {"exposure": 0.01}}, "simulator_options.exposure", "needs wind"),
    ({"simulator_options": {"frame_rate": -30.0, "wind": [1.0, 0.0]}}, "simulator_options", "frame_rate"),
    # outside the model's valid range: sigma_px above half the image (cn2 = 1e-3: 1.8e5 px)
    ({"scene": {"preset": "fig10", "cn2": 1e-3}}, "scene.cn2", "sigma_px"),
    ({"scene": {"preset": "fig10", "cn2": {"loguniform": [1e-15, 1e-10]}}}, "scene.cn2", "sigma_px"),
]


@pytest.mark.parametrize("change, key, what", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_config_is_refused_before_any_work_naming_the_field(tmp_path, no_device_work, change, key, what):
    good, corrupt, empty = _bad_images(tmp_path)
    if change == "corrupt":
        change = {"images": [good, corrupt]}
    elif change == "empty":
        change = {"images": [empty]}
    elif change == "nan":
        a = np.ones((40, 40, 3), np.float32)
        a[3, 3, 1] = np.nan
        turb.write_exr(str(tmp_path / "nan.exr"), a)
        change = {"images": [good, str(tmp_path / "nan.exr")]}
    d = tmp_path / "never"
    with pytest.raises(td.DatasetConfigError, match=re.escape(f"dataset config: {key}")) as e:
        td.generate(dict(BASE, **change), str(d), workers=0, progress=False)
    assert what in str(e.value)
    assert not d.exists()  # nothing written: no folder, lock, dataset.json or shards/


def test_bad_run_arguments(tmp_path):
    for bad in (0, -1.0, float("inf"), float("nan"), "60", True):
        with pytest.raises(turb.InvalidArgumentError, match="worker_timeout"):
            td.generate(BASE, str(tmp_path / "o"), workers=0, progress=False, worker_timeout=bad)
    assert not (tmp_path / "o").exists()
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps(BASE))
    r = subprocess.run([sys.executable, "-m", "turb", "dataset", str(cfg), "-o", str(tmp_path / "o"), "--workers",
                        "0", "--worker-timeout", "-1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "worker_timeout = -1.0: must be" in r.stderr and not (tmp_path / "o").exists()
    pytest.importorskip("distributed")
    with pytest.raises(turb.InvalidArgumentError, match="client must be a distributed.Client"):
        td.warm_up("tcp://127.0.0.1:8786")


def test_failed_start_leaves_the_folder_as_it_was_and_the_rerun_succeeds(tmp_path, monkeypatch):
    """A failure before the first shard (here: the render itself) removes what the run
    created; an existing folder keeps only what it had."""
    import turb.dataset.run as run
    d = tmp_path / "out"
    d.mkdir()
    (d / "notes.txt").write_text("mine")

    def broken(cfg, j):
        raise RuntimeError("render failed")
    monkeypatch.setattr(run, "render_shard", broken)
    with pytest.raises(RuntimeError, match="render failed"):
        td.generate(BASE, str(d), workers=0, progress=False)
    assert sorted(os.listdir(d)) == ["notes.txt"]
    with pytest.raises(RuntimeError):
        td.generate(BASE, str(tmp_path / "new" / "deeper"), workers=0, progress=False)
    assert not (tmp_path / "new").exists()
    monkeypatch.undo()
    res = td.generate(BASE, str(d), workers=0, progress=False)
    assert res["written"] == 2 and len(td.open(str(d))) == 4
    assert not (d / ".lock").exists()  # a finished dataset keeps no lock file


def test_corrected_config_takes_over_an_unfinished_start_of_another(tmp_path):
    """What an older release left after a bad config (.lock, an incomplete dataset.json,
    empty shards/): the corrected config's run takes the folder over. A folder holding
    samples of another config is still refused."""
    d = tmp_path / "out"
    (d / "shards").mkdir(parents=True)
    (d / ".parts").mkdir()
    (d / ".lock").write_text("")
    (d / "dataset.json").write_text(json.dumps({"config_sha256": "0" * 64, "complete": False, "config": {}}))
    res = td.generate(BASE, str(d), workers=0, progress=False)
    assert res["written"] == 2
    info = json.loads((d / "dataset.json").read_text())
    assert info["complete"] and info["config_sha256"] != "0" * 64 and not (d / ".lock").exists()
    with pytest.raises(td.DatasetConfigError, match="another config"):
        td.generate(dict(BASE, seed=4), str(d), workers=0, progress=False)


def test_every_worker_killed_stops_the_run_with_a_clear_error(tmp_path):
    """One `dask worker --no-nanny` process, SIGKILLed after the first shard: no nanny
    restarts it, so the scheduler has no worker; the run must say so within
    worker_timeout (plus the watchdog's 1 s poll), not wait forever."""
    pytest.importorskip("distributed")
    import logging

    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=None,
                           silence_logs=logging.ERROR)  # tcp: the worker is another process
    client = Client(cluster)
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address,
                             "--no-nanny", "--nthreads", "1", "--no-dashboard"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        client.wait_for_workers(1, timeout=120)
        cfg = dict(BASE, samples=8)  # 4 shards

        def kill_all(j, c):
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                proc.wait()

        box = {}

        def target():
            try:
                td.generate(cfg, str(tmp_path / "o"), client=client, progress=False, on_shard=kill_all,
                            worker_timeout=3)
            except BaseException as e:  # noqa: BLE001  (the test inspects it)
                box["e"] = e
        t = threading.Thread(target=target, daemon=True)
        t0 = time.monotonic()
        t.start()
        t.join(120)
        assert not t.is_alive(), "the run hung with every worker dead"
        assert isinstance(box.get("e"), turb.TurbError), box
        assert "no Dask worker alive for 3 s" in str(box["e"]) and "rerun" in str(box["e"])
        assert time.monotonic() - t0 < 110
        # the shard written before the kill is kept and verifies: the rerun resumes it
        assert json.loads((tmp_path / "o" / "dataset.json").read_text())["complete"] is False
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        client.close()
        cluster.close()
    res = td.generate(cfg, str(tmp_path / "o"), workers=0, progress=False)
    assert res["skipped"] >= 1 and res["skipped"] + res["written"] == 4


def test_small_images_are_upscaled_within_the_source_range_and_recorded(tmp_path):
    """A 16x16 8-bit chart fitted to 64x64: Lanczos alone rings outside [0, 1]; the clean
    image must stay within the decoded source's range (8-bit values / 255, as stored: no
    sRGB decoding), with a warning and the manifest's resample columns."""
    from PIL import Image
    src8 = (make_chart(64, 64)[::4, ::4] * 255).astype(np.uint8)
    Image.fromarray(src8).save(tmp_path / "small.png")
    cfg = dict(BASE, images=[str(tmp_path / "small.png")], size=[64, 64], samples=2, samples_per_shard=2,
               outputs=["clean"], scene={"preset": "fig10", "cn2": 2e-12})
    with pytest.warns(td.DatasetWarning) as rec:
        td.generate(cfg, str(tmp_path / "o"), workers=0, progress=False)
    msgs = [str(w.message) for w in rec]
    assert any("upscaled" in m and "1 of 1" in m for m in msgs)
    assert any("Rytov variance" in m for m in msgs)  # cn2 = 2e-12 over 2 km: sigma_R^2 = 475
    assert json.loads((tmp_path / "o" / "dataset.json").read_text())["warnings"] == msgs
    lo, hi = src8.min(axis=(0, 1)) / 255.0, src8.max(axis=(0, 1)) / 255.0
    p = turb.preset("fig10")
    k = 2 * math.pi / p.wavelength
    rytov = 1.23 * 2e-12 * k ** (7 / 6) * p.distance ** (11 / 6)  # Andrews & Phillips Eq. 8.31
    for s in td.open(str(tmp_path / "o")):
        c, m = s["clean"], s["meta"]
        assert (c >= lo.astype(np.float32) - 1e-7).all() and (c <= hi.astype(np.float32) + 1e-7).all()
        assert m["resample"] == "lanczos_clipped" and m["resample_scale"] == 4.0
        assert m["source_box"] == [0, 0, 16, 16]
        assert m["rytov_variance"] == pytest.approx(rytov, rel=1e-12)
    # the ringing the clip removes is real: Lanczos alone leaves the source's range
    r = np.asarray(Image.fromarray((src8[..., 0] / 255).astype(np.float32)).resize((64, 64), Image.Resampling.LANCZOS))
    assert r.min() < lo[0] - 0.01 or r.max() > hi[0] + 0.01


def test_paper_scenes_give_no_warning_and_a_strong_one_does():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ("fig10", "fig11", "fig12"):
            td.validate_config(dict(BASE, size=[256, 256], scene={"preset": name}))
    with pytest.warns(td.DatasetWarning) as rec:  # D/r0 = 17.1 (1e-11 / 3.6e-13)^(3/5) = 128
        td.validate_config(dict(BASE, size=[1024, 1024], scene={"preset": "fig10", "cn2": 1e-11}))
    msgs = [str(w.message) for w in rec]
    assert any(re.search("D/r0 up to 12[0-9] is above 50", m) for m in msgs), msgs
    assert any("Rytov variance up to" in m for m in msgs), msgs
    with pytest.warns(td.DatasetWarning, match="sigma_px up to"):
        td.validate_config(dict(BASE, size=[16, 16]))  # fig10: 3.36 px > 16 / 8


@pytest.mark.parametrize("samples, size, fps", [(64, 256, 1), (64, 256, 4), (8, 64, 1), (12, 64, 3), (5000, 1024, 1)])
def test_default_shards_feed_every_worker(samples, size, fps):
    """The user's set (64 samples at 256^2) gave 2 shards of 32: one of two workers idle.
    Default shards are now at least min(16, scenes) (whole scenes, <= 64 MiB of float32)."""
    cfg = td.validate_config({"images": ["chart"], "size": [size, size], "samples": samples,
                              "frames_per_scene": fps})
    sps = cfg["samples_per_shard"]
    scenes = -(-samples // fps)
    assert sps % fps == 0
    assert td.num_shards(cfg) >= min(16, scenes)
    assert sps * 4 * size * size * 8 <= 64 << 20 or sps == fps  # 2 x 3 channels + 2 field channels


def _docs():
    with open(os.path.join(ROOT, "docs", "dataset.md"), encoding="utf-8") as fh:
        return fh.read()


def test_loader_example_with_more_workers_than_shards(tmp_path):
    """docs/dataset.md's loader caps num_workers at the shard count; webdataset splits the
    shards over DataLoader workers (its WORKER / NUM_WORKERS variables stand in for torch's
    worker info here): with 4 workers on 2 shards, workers 2 and 3 would raise
    "fewer shards than workers"; with the example's cap every sample comes once."""
    wds = pytest.importorskip("webdataset")
    doc = _docs()
    assert "num_workers = min(4, len(urls))" in doc and "num_workers=num_workers" in doc
    for name in sorted(os.listdir(os.path.join(ROOT, "docs"))):  # every guide's DataLoader is capped
        if name.endswith(".md"):
            with open(os.path.join(ROOT, "docs", name), encoding="utf-8") as fh:
                text = fh.read()
            for line in text.splitlines():
                if "DataLoader(" in line and "num_workers" in line:
                    assert "num_workers=num_workers" in line and "num_workers = min(" in text, (name, line)
    d = str(tmp_path / "o")
    td.generate(dict(BASE, samples=4, samples_per_shard=2), d, workers=0, progress=False)
    urls = sorted(os.path.join(d, "shards", f) for f in os.listdir(os.path.join(d, "shards")))
    assert len(urls) == 2

    def worker_samples(worker, num_workers):
        os.environ["WORKER"], os.environ["NUM_WORKERS"] = str(worker), str(num_workers)
        try:
            ds = wds.WebDataset(urls, shardshuffle=False).decode(td.wds_decoder).to_tuple("distorted.npy", "json")
            return [m["index"] for _, m in ds]
        finally:
            del os.environ["WORKER"], os.environ["NUM_WORKERS"]
    with pytest.raises(ValueError, match="fewer shards than workers"):
        worker_samples(3, 4)
    num_workers = min(4, len(urls))
    got = [i for w in range(num_workers) for i in worker_samples(w, num_workers)]
    assert sorted(got) == list(range(4))


def test_manifest_columns_documented_equal_written(tmp_path):
    """Every column of docs/dataset.md's manifest table is written, and every written
    column is documented (`name_*` stands for each output's column)."""
    from turb.dataset.manifest import _schema
    doc = _docs()
    table = doc[doc.index("The manifest (pyarrow/parquet) has per sample:"):]
    table = table[:table.index("\n\n", table.index("| columns |"))]
    documented = set()
    for line in table.splitlines()[2:]:
        documented |= set(re.findall(r"`([a-z0-9_*]+)`", line.split("|")[1]))
    written = set(_schema().names)
    stars = {n for n in documented if n.endswith("*")}
    for n in stars:
        hits = {w for w in written if w.startswith(n[:-1])}
        assert hits, n
        written -= hits
    assert documented - stars == written
    td.generate(dict(BASE, samples=2), str(tmp_path / "o"), workers=0, progress=False)
    row = td.open(str(tmp_path / "o")).manifest[0]
    assert set(row) == set(_schema().names)


_SCRIPT = """
import sys
import turb.dataset
cfg = {{"images": ["chart"], "size": [32, 32], "samples": 2}}
{call}
"""


def test_script_without_main_guard_gets_a_clear_error(tmp_path):
    """generate() on a LocalCluster at a script's top level: spawned workers import the
    script again ("Nanny failed to start" and a misleading "another run is writing" before);
    now refused before any work with the guard to add. Under the guard the check passes."""
    out = tmp_path / "o"
    bad = tmp_path / "bad.py"
    bad.write_text(_SCRIPT.format(call=f"turb.dataset.generate(cfg, {str(out)!r}, workers=1)"))
    r = subprocess.run([sys.executable, str(bad)], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert 'if __name__ == "__main__":' in r.stderr and "line 5" in r.stderr, r.stderr
    assert "another turb dataset run" not in r.stderr and not out.exists()
    good = tmp_path / "good.py"
    good.write_text(_SCRIPT.format(call="from turb.dataset.run import _unguarded_main_call\n"
                                        "print('top', _unguarded_main_call())\n"
                                        "if __name__ == '__main__':\n"
                                        "    print('guarded', _unguarded_main_call())"))
    r = subprocess.run([sys.executable, str(good)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "guarded None" in r.stdout and f"top ('{good}', 6)" in r.stdout


def test_generate_inside_a_spawned_import_is_refused(tmp_path):
    """What a spawned worker does with an unguarded script: runs it as __mp_main__. There
    generate() must refuse at once (not start a cluster, not touch the folder)."""
    code = compile(f"import turb.dataset\nturb.dataset.generate({BASE!r}, {str(tmp_path / 'o')!r})\n",
                   str(tmp_path / "script.py"), "exec")
    with pytest.raises(turb.TurbError, match=re.escape('if __name__ == "__main__":')):
        exec(code, {"__name__": "__mp_main__"})
    assert not (tmp_path / "o").exists()
