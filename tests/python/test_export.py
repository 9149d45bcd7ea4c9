"""``turb dataset export`` (turb/dataset/exporters.py): a dataset rewritten as TMT mp4 folders,
DATUM LMDBs and PNG pairs, read back the way those codes read them.

References: the float frames of the dataset through turb.dataset.open (the reader, not the
exporter) turned into code values by the formulas written out here (round(clip(v, 0, 1) * 255),
and IEC 61966-2-1 sRGB); DATUM's loader (xg416/DATUM code/data/dataset_LMDB_train.py):
lmdb opened read-only without lock, txn.get of "{video_name}_{frame:05d}", np.frombuffer
uint8 reshaped (h, w, 3) in BGR order, and the info JSON's dict values; TMT's loader
(xg416/TMT code/data/dataset_video_train.py): the same NAME under gt/, turb/, blur/,
decoded here with PyAV (TMT uses OpenCV's FFmpeg); D/r0 from Fried's spherical-wave
formula r0 = (0.423 k^2 Cn^2 L 3/8)^(-3/5) for a constant Cn^2."""

import io
import json
import math
import os
import subprocess
import sys
import tarfile

import numpy as np
import pytest

import turb
import turb.dataset as td
from turb.io.exr import read_exr

pytest.importorskip("pyarrow")
av = pytest.importorskip("av")


def need_lmdb():
    """py-lmdb, for the datum layout only (the other layouts are tested without it)."""
    return pytest.importorskip("lmdb")

CFG = {"images": ["chart"], "size": [16, 24], "samples": 4, "frames_per_scene": 2, "seed": 5,
       "scene": {"preset": "fig10", "cn2": {"loguniform": [2e-15, 8e-15]}}, "samples_per_shard": 2,
       "outputs": ["clean", "distorted", "field", "tilt", "blur"], "simulator_options": {"blur": "mean"}}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("ds") / "d")
    td.generate(CFG, d, workers=0, progress=False)
    return d


def codes(v):
    """round(clip(v, 0, 1) * 255), half to even, as uint8 (H, W, C)."""
    v = np.asarray(v, dtype=np.float64)
    return np.rint(np.clip(v, 0, 1) * 255).astype(np.uint8)


def srgb(v):
    """IEC 61966-2-1 encoding, in float64."""
    v = np.clip(np.asarray(v, dtype=np.float64), 0, 1)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def samples(d):
    return {s["meta"]["key"]: s for s in td.open(d)}


def datum_read(root, split, modality, info):
    """DATUM's DataLoaderTurbVideo read: every frame of every video, RGB."""
    env = need_lmdb().open(os.path.join(root, f"{split}_{modality}"), readonly=True, lock=False, readahead=True,
                    map_size=1 << 30)
    txn = env.begin()
    out = {}
    for v in info.values():
        if type(v) is dict:
            frames = []
            for fi in range(v["length"]):
                buf = txn.get("{:s}_{:05d}".format(v["video_name"], fi).encode())
                frames.append(np.frombuffer(buf, dtype="uint8").reshape(v["h"], v["w"], 3)[:, :, ::-1])
            out[v["video_name"]] = frames
    env.close()
    return out


def mp4_frames(path):
    with av.open(path) as c:
        st = c.streams.video[0]
        rate = float(st.average_rate)
        return [f.to_ndarray(format="rgb24") for f in c.decode(st)], rate


def test_pairs_match_by_name_and_code_values(dataset, tmp_path):
    from PIL import Image
    out = str(tmp_path / "pairs")
    res = td.export(dataset, out, "pairs")
    assert res["videos"] == 4 and res["frames"] == 4
    got = samples(dataset)
    for sub in ("clean", "distorted", "tilt", "blur"):
        assert sorted(os.listdir(os.path.join(out, sub))) == sorted(k + ".png" for k in got)
    for k, s in got.items():
        for o in ("clean", "distorted", "tilt", "blur"):
            a = np.asarray(Image.open(os.path.join(out, o, k + ".png")))
            assert a.shape == (16, 24, 3) and a.dtype == np.uint8
            assert np.array_equal(a, codes(s[o])), (k, o)
        f = read_exr(os.path.join(out, "field", k + ".exr"))[0]
        assert np.array_equal(f, s["field"])
        meta = json.load(open(os.path.join(out, "meta", k + ".json")))
        assert meta["samples"] == [s["meta"]["index"]] and meta["transfer"] == "none"
    assert json.load(open(os.path.join(out, "export.json")))["layout"] == "pairs"


def test_srgb_transfer(dataset, tmp_path):
    from PIL import Image
    out = str(tmp_path / "p")
    td.export(dataset, out, "pairs", transfer="srgb")
    for k, s in samples(dataset).items():
        a = np.asarray(Image.open(os.path.join(out, "distorted", k + ".png"))).astype(int)
        want = np.rint(srgb(s["distorted"]) * 255).astype(int)
        # float32 against float64 evaluation: a code value may round the other way at a .5 boundary
        assert np.max(np.abs(a - want)) <= 1 and np.mean(a != want) < 1e-2
        assert json.load(open(os.path.join(out, "meta", k + ".json")))["transfer"] == "srgb"


def test_datum_lmdb_read_as_datum_reads_it(dataset, tmp_path):
    need_lmdb()
    out = str(tmp_path / "datum")
    res = td.export(dataset, out, "datum", split="train")
    assert res["videos"] == 2 and res["frames"] == 4  # a video per scene: frames_per_scene = 2
    info = json.load(open(os.path.join(out, "train_info.json")))
    assert info["num_videos"] == 2 and info["num_frames"] == 4
    vids = [v for v in info.values() if type(v) is dict]
    assert len(vids) == 2
    got = samples(dataset)
    keys = sorted(got)
    for m, o in (("gt", "clean"), ("turb", "distorted"), ("tilt", "tilt"), ("blur", "blur")):
        frames = datum_read(out, "train", m, info)
        assert sorted(frames) == [keys[0], keys[2]]
        for name, fr in frames.items():
            i = keys.index(name)
            assert len(fr) == 2
            for fi in range(2):
                assert np.array_equal(fr[fi], codes(got[keys[i + fi]][o])), (m, name, fi)
    for v in vids:
        assert (v["h"], v["w"], v["length"]) == (16, 24, 2)
        r = got[v["video_name"]]["meta"]
        k = 2 * math.pi / r["wavelength"]
        r0 = (0.423 * k ** 2 * r["cn2"] * r["distance"] * 3 / 8) ** (-3 / 5)
        aperture = r["aperture"] or r["focal_length"] / r["f_number"]
        assert v["turb_level"] == pytest.approx(aperture / r0, rel=2e-3)


@pytest.mark.parametrize("crf", [0, None])
def test_tmt_mp4_frames(dataset, tmp_path, crf):
    out = str(tmp_path / f"tmt{crf}")
    td.export(dataset, out, "tmt", crf=crf)
    got = samples(dataset)
    keys = sorted(got)
    names = sorted(os.listdir(os.path.join(out, "gt")))
    assert names == [keys[0] + ".mp4", keys[2] + ".mp4"]
    for sub, o in (("gt", "clean"), ("turb", "distorted"), ("blur", "blur")):
        assert sorted(os.listdir(os.path.join(out, sub))) == names  # TMT opens the same name in each
        for n in names:
            fr, rate = mp4_frames(os.path.join(out, sub, n))
            assert len(fr) == 2 and rate == pytest.approx(25.0)
            i = keys.index(n[:-4])
            for fi in range(2):
                want = codes(got[keys[i + fi]][o]).astype(int)
                err = np.abs(fr[fi].astype(int) - want)
                if crf == 0:  # libx264rgb at crf 0: lossless RGB
                    assert err.max() == 0
                else:  # YUV 4:2:0 at crf 18: lossy; measured PSNR 30-40 dB on these small chart frames
                    mse = np.mean(err.astype(float) ** 2)
                    assert 10 * math.log10(255 ** 2 / max(mse, 1e-9)) > 25, (sub, n, fi)
    assert not os.path.exists(os.path.join(out, "tilt"))


def _clip_dataset(src, dst):
    """A one-clip dataset in the agreed clip storage (KEY.clean.exr once, KEY.<out>.<f:05d>.exr per
    frame, KEY.json; one manifest row with clip_frames and fps), made by hand from the first
    scene's two frames and a third frame copied from the next scene."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    got = samples(src)
    keys = sorted(got)
    members = {}
    with tarfile.open(os.path.join(src, "shards", "shard-000000.tar")) as tf:
        for ti in tf:
            members[ti.name] = tf.extractfile(ti).read()
    with tarfile.open(os.path.join(src, "shards", "shard-000001.tar")) as tf:
        for ti in tf:
            members[ti.name] = tf.extractfile(ti).read()
    key = keys[0]
    os.makedirs(os.path.join(dst, "shards"))
    with tarfile.open(os.path.join(dst, "shards", "shard-000000.tar"), "w") as tf:
        def add(name, data):
            ti = tarfile.TarInfo(name)
            ti.size = len(data)
            tf.addfile(ti, io.BytesIO(data))
        add(f"{key}.clean.exr", members[f"{keys[0]}.clean.exr"])
        for f, k in enumerate(keys[:3]):
            for o in ("distorted", "tilt", "blur"):
                add(f"{key}.{o}.{f:05d}.exr", members[f"{k}.{o}.exr"])
        add(f"{key}.json", json.dumps({"clip_frames": 3, "fps": 30.0}).encode())
    row = dict(got[key]["meta"], clip_frames=3, fps=30.0)
    for o in td.OUTPUTS + ("json",):
        row[f"file_{o}"] = row[f"sha256_{o}"] = None
    pq.write_table(pa.Table.from_pylist([row]), os.path.join(dst, "manifest.parquet"))
    info = json.load(open(os.path.join(src, "dataset.json")))
    info["config"] = dict(info["config"], clip={"frames": 3, "fps": 30.0}, samples=1)
    json.dump(info, open(os.path.join(dst, "dataset.json"), "w"))
    return got, keys


def test_clips_export_as_videos(dataset, tmp_path):
    clip = str(tmp_path / "clip")
    got, keys = _clip_dataset(dataset, clip)
    want = {"gt": [codes(got[keys[0]]["clean"])] * 3,
            "turb": [codes(got[k]["distorted"]) for k in keys[:3]],
            "tilt": [codes(got[k]["tilt"]) for k in keys[:3]]}
    out = str(tmp_path / "ct")
    assert td.export(clip, out, "tmt", crf=0)["frames"] == 3
    for sub in ("gt", "turb"):
        fr, rate = mp4_frames(os.path.join(out, sub, keys[0] + ".mp4"))
        assert rate == pytest.approx(30.0) and len(fr) == 3
        assert all(np.array_equal(a, b) for a, b in zip(fr, want[sub]))
    out = str(tmp_path / "cd")
    need_lmdb()
    td.export(clip, out, "datum", split="test")
    info = json.load(open(os.path.join(out, "test_info.json")))
    assert info["num_videos"] == 1 and info["0"]["length"] == 3 and info["0"]["fps"] == 30.0
    for m in ("gt", "turb", "tilt"):
        fr = datum_read(out, "test", m, info)[keys[0]]
        assert all(np.array_equal(a, b) for a, b in zip(fr, want[m]))
    out = str(tmp_path / "cp")
    td.export(clip, out, "pairs")
    assert sorted(os.listdir(os.path.join(out, "distorted"))) == [f"{keys[0]}_{f:05d}.png" for f in range(3)]


def _listing(d):
    return sorted(os.listdir(d))


@pytest.mark.parametrize("kw, field", [
    ({"layout": "lmdb"}, "layout"), ({"layout": None}, "layout"), ({"transfer": "gamma"}, "transfer"),
    ({"split": "a/b"}, "split"), ({"crf": 60, "layout": "tmt"}, "crf"), ({"crf": 18, "layout": "datum"}, "crf"),
])
def test_bad_arguments_refused_before_writing(dataset, tmp_path, kw, field):
    kw = dict({"layout": "pairs"}, **kw)
    before = _listing(tmp_path)
    with pytest.raises(td.ExportError, match=f"dataset export: {field}:"):
        td.export(dataset, str(tmp_path / "o"), **kw)
    assert _listing(tmp_path) == before


def test_bad_folders_refused(dataset, tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("x")
    with pytest.raises(td.ExportError, match="out: .* exists"):
        td.export(dataset, str(full), "pairs")
    assert _listing(full) == ["keep.txt"]
    with pytest.raises(td.ExportError, match="out: .*overlaps"):
        td.export(dataset, os.path.join(dataset, "exp"), "pairs")
    with pytest.raises(td.ExportError, match="out: its parent folder"):
        td.export(dataset, str(tmp_path / "no" / "such"), "pairs")
    with pytest.raises(td.ExportError, match="dataset: .*not a folder"):
        td.export(str(tmp_path / "missing"), str(tmp_path / "o"), "pairs")
    with pytest.raises(td.ExportError, match="dataset: .*manifest"):
        td.export(str(full), str(tmp_path / "o"), "pairs")
    assert not os.path.exists(tmp_path / "o")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert td.export(dataset, str(empty), "pairs")["frames"] == 4  # an empty folder is filled


def test_tmt_needs_blur_and_npy_datasets(tmp_path):
    from PIL import Image
    d = str(tmp_path / "nb")
    td.generate(dict(CFG, outputs=["clean", "distorted", "field"], samples=2, format="npy"), d, workers=0,
                progress=False)
    td.export(d, str(tmp_path / "p"), "pairs")
    for k, s in samples(d).items():
        a = np.asarray(Image.open(str(tmp_path / "p" / "distorted" / (k + ".png"))))
        assert np.array_equal(a, codes(s["distorted"]))
        assert np.array_equal(read_exr(str(tmp_path / "p" / "field" / (k + ".exr")))[0], s["field"])
    with pytest.raises(td.ExportError, match="layout: tmt needs the outputs clean, distorted, blur"):
        td.export(d, str(tmp_path / "o"), "tmt")
    assert not os.path.exists(tmp_path / "o")
    td.export(d, str(tmp_path / "o"), "tmt", blur=False)
    assert sorted(os.listdir(tmp_path / "o")) == ["export.json", "gt", "meta", "turb"]


def test_corrupt_shard_leaves_nothing(dataset, tmp_path):
    import shutil
    bad = str(tmp_path / "bad")
    shutil.copytree(dataset, bad)
    p = os.path.join(bad, "shards", "shard-000001.tar")
    with tarfile.open(p) as tf:
        mem = [(ti, tf.extractfile(ti).read()) for ti in tf]
    with tarfile.open(p, "w") as tf:
        for ti, data in mem:
            if ti.name.endswith(".distorted.exr"):
                data = data[:-8] + b"\0" * 8
            tf.addfile(ti, io.BytesIO(data))
    before = _listing(tmp_path)
    with pytest.raises(turb.TurbIOError, match="corrupt"):
        td.export(bad, str(tmp_path / "o"), "pairs")
    assert _listing(tmp_path) == before  # neither the output nor a temporary


def test_cli(dataset, tmp_path):
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "turb", "dataset", "export", dataset, "--layout", "avi", "-o",
                        str(tmp_path / "o")], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "layout: must be one of tmt, datum, pairs, got 'avi'" in r.stderr
    assert not os.path.exists(tmp_path / "o")
    r = subprocess.run([sys.executable, "-m", "turb", "dataset", "export", dataset, "--layout", "tmt", "-o",
                        str(tmp_path / "o"), "-q"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert "exported 2 videos (4 frames)" in r.stdout
    assert sorted(os.listdir(tmp_path / "o")) == ["blur", "export.json", "gt", "meta", "turb"]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, OSError(28, "No space left on device")])
def test_failure_mid_export_leaves_nothing(dataset, tmp_path, monkeypatch, exc):
    from turb.dataset import exporters
    real, calls = exporters._write_video, []

    def second_fails(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise exc
        return real(*a, **k)

    monkeypatch.setattr(exporters, "_write_video", second_fails)
    before = _listing(tmp_path)
    with pytest.raises(type(exc) if isinstance(exc, BaseException) else exc):
        td.export(dataset, str(tmp_path / "o"), "tmt")
    assert len(calls) == 2 and _listing(tmp_path) == before


def test_sensor_tone_is_not_encoded_twice(tmp_path):
    from PIL import Image
    d = str(tmp_path / "s")
    td.generate(dict(CFG, outputs=["clean", "distorted"], samples=2, frames_per_scene=1,
                     simulator_options={"blur": "mean", "sensor": {"tone": "srgb", "read_noise": 1.0}}),
                d, workers=0, progress=False)
    out = tmp_path / "p"
    td.export(d, str(out), "pairs", transfer="srgb")
    for k, s in samples(d).items():
        dist = np.asarray(Image.open(str(out / "distorted" / (k + ".png"))))
        assert np.array_equal(dist, codes(s["distorted"]))  # the sensor's sRGB frame as it is
        clean = np.asarray(Image.open(str(out / "clean" / (k + ".png")))).astype(int)
        assert np.max(np.abs(clean - np.rint(srgb(s["clean"]) * 255))) <= 1  # the linear clean image encoded
        assert json.load(open(out / "meta" / (k + ".json")))["distorted_tone_from_sensor"] is True


def test_webdataset_window_of_a_clip(dataset, tmp_path):
    """docs/training.md's loader: a window of a clip's frames by member name (numpy for torch)."""
    wds = pytest.importorskip("webdataset")
    clip = str(tmp_path / "clip")
    got, keys = _clip_dataset(dataset, clip)
    names = [f"distorted.{f:05d}.exr" for f in range(2)]
    ds = (wds.WebDataset([os.path.join(clip, "shards", "shard-000000.tar")], shardshuffle=False)
          .decode(td.wds_decoder).to_tuple(*names, "clean.exr", "json"))
    (f0, f1, clean, meta), = list(ds)
    assert np.array_equal(np.stack([f0, f1]), np.stack([got[k]["distorted"] for k in keys[:2]]))
    assert np.array_equal(clean, got[keys[0]]["clean"]) and meta["fps"] == 30.0
