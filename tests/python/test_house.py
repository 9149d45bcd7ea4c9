"""The house rules that a user meets: names and codes come from the C library,
one version everywhere, no compiler chatter on a cold kernel cache, and the
plan's every choice readable as fields."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import turb
from turb import _errors, _turb

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_one_version_source():
    cmake = open(os.path.join(ROOT, "CMakeLists.txt")).read()
    v = re.search(r"project\(turb VERSION ([0-9.]+)", cmake).group(1)
    assert turb.__version__ == v
    assert turb.version_info == tuple(int(x) for x in v.split("."))
    from importlib.metadata import version
    assert version("turb") == v


def test_status_codes_and_exceptions_come_from_the_c_enum():
    s = _turb.STATUS
    assert s["OK"] == 0 and _turb.STATUS_MAX == max(s.values())
    # every non-OK code has its own exception class whose status is that code
    for name, code in s.items():
        if name == "OK":
            continue
        cls = _errors._BY_STATUS[code]
        assert cls.status == code, name
        assert _turb.strerror(code) != "unknown status code"
    assert issubclass(_errors._BY_STATUS[s["ERR_NO_MEMORY"]], MemoryError)
    assert _errors._BY_STATUS[s["ERR_NO_MEMORY"]] is not turb.TooLargeError
    assert issubclass(_errors._BY_STATUS[s["ERR_INVALID_ARG"]], ValueError)


def test_param_names_come_from_the_c_list():
    p = turb.preset("fig10")
    d = p.as_dict()
    assert tuple(_turb.PARAM_INPUTS) == turb.params._INPUTS
    assert set(_turb.PARAM_INPUTS) | set(_turb.PARAM_DERIVED) == set(d)
    # round trip through the binding's dict conversion
    assert _turb.derive({k: d[k] for k in _turb.PARAM_INPUTS})["sigma_px"] == p.sigma_px


def test_plan_info_carries_every_choice(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (64, 80), context=ctx)
    i = sim.info
    rep = sim.plan_report()
    # the report prints the same choices the fields hold
    assert f"kc = {i['kc']:.2f}" in rep
    assert f"high grid {i['grid_height']}x{i['grid_width']}" in rep
    assert f"coarse grid {i['coarse_grid']}x{i['coarse_grid']} every {i['coarse_spacing']} px" in rep
    assert f"wave lattice {i['wave_lattice_side']}x{i['wave_lattice_side']}, period {i['wave_lattice_period']} px" in rep
    assert i["grid_height"] == 64 + i["margin"] or i["grid_height"] > 64 + i["margin"]
    assert i["n_waves"] == i["wave_lattice_side"] ** 2
    assert i["alias_terms"] == (2 * i["alias_rings"] + 1) ** 2 - 1
    assert i["fft_backend"] in rep


def test_frames_run_on_the_c_stream_and_stop_early(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (40, 30), context=ctx, seed=3)
    img = np.random.default_rng(2).random((40, 30, 3), dtype=np.float32)
    got = []
    for i, f in sim.frames(img, 50, start=5):
        got.append((i, f))
        if i == 8:
            break
    assert [i for i, _ in got] == [5, 6, 7, 8]
    for i, f in got:
        assert np.array_equal(f, sim.render(img, i))
    # the plan is free again after leaving the loop early
    assert np.array_equal(sim.render(img, 9), next(iter(sim.frames(img, 1, start=9)))[1])


def test_sink_errors_reach_the_caller(ctx):
    sim = turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx)
    img = np.zeros((16, 16, 1), np.float32)

    def sink(i, frame):
        raise KeyError("from the sink")

    with pytest.raises(KeyError, match="from the sink"):
        sim._plan.stream(0, 0, 3, img, 0, sink)


@pytest.mark.slow
@pytest.mark.parametrize("fft", ["fftw", "clfft"])
def test_no_compiler_chatter_on_a_cold_kernel_cache(tmp_path, fft):
    """A first plan and render of every preset, every warp, the frozen-flow and both blur paths with an
    empty PoCL cache print nothing on stderr, and leave the process environment as it was. The kernels
    build without warnings on the CPU target of this machine (16-wide vectors only where the device
    has them: kernels/warp.cl); clFFT's generated kernels are quieted around its first bake only."""
    code = """
import ctypes, numpy as np, turb, sys
libc = ctypes.CDLL(None); libc.getenv.restype = ctypes.c_char_p
ctx = turb.Context(fft=sys.argv[1])
for c in (1, 3):
    img = np.zeros((37, 40, c) if c > 1 else (37, 40), np.float32)
    for pre in ("fig10", "fig11", "fig12"):
        with turb.Simulator(turb.preset(pre), (37, 40), context=ctx) as s:
            s.render(img, 0); s.render(img, 0, "gather")
    with turb.Simulator(turb.preset("fig10"), (37, 40), context=ctx, wind=(1.0, 0.0)) as s:
        s.render(img, 3)
    for blur in ("mean", "random"):
        with turb.Simulator(turb.preset("fig10"), (37, 40), context=ctx, blur=blur) as s:
            s.render(img, 0)
assert libc.getenv(b"POCL_EXTRA_BUILD_FLAGS") is None, "the process environment changed"
print("ok")
"""
    env = dict(os.environ, POCL_CACHE_DIR=str(tmp_path / "pocl"))
    env.pop("TURB_VERBOSE", None)
    env.pop("POCL_EXTRA_BUILD_FLAGS", None)
    env.pop("TURB_FFT", None)
    r = subprocess.run([sys.executable, "-c", code, fft], capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "ok\n"
    assert r.stderr == "", r.stderr


# --------------------------------------------------------------------------------------
# the Python package: no import cycle, one atomic writer

PKG = os.path.join(ROOT, "python", "turb")


def _package_modules(pkg=PKG):
    """{dotted name: path} of every Python module of the turb package's source tree."""
    out = {}
    top = os.path.dirname(pkg)
    for d, dirs, files in os.walk(pkg):
        dirs[:] = [x for x in dirs if x != "__pycache__"]
        for f in files:
            if f.endswith(".py"):
                parts = os.path.relpath(os.path.join(d, f), top)[:-3].split(os.sep)
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                out[".".join(parts)] = os.path.join(d, f)
    return out


def _import_graph(mods):
    """{module: the turb modules it imports}, from each module's source (ast). Every import
    counts, those inside functions too: a lazy import is still a dependency, and modules
    that import each other lazily still cannot be understood or moved one at a time."""
    import ast
    known = set(mods) | {"turb._turb"}  # the compiled binding
    graph = {}
    for name, path in mods.items():
        pkg = name if path.endswith("__init__.py") else name.rpartition(".")[0]
        deps = set()
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read(), path)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[:len(pkg.split(".")) - (node.level - 1)]
                    base = ".".join(base + ([node.module] if node.module else []))
                else:
                    base = node.module
                # `from P import X`: the module P.X if there is one, else P (X is a name in P)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in known:  # a name inside a module, or not turb at all
                    t = t.rpartition(".")[0]
                if t and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


def _cycles(graph):
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_cycles():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_the_turb_package_has_no_import_cycle():
    graph = _import_graph(_package_modules())
    # the graph sees the imports (relative, lazy, of a name or of a module) ...
    assert "turb.cli._common" in graph["turb.cli.render"]
    assert "turb.cli.flow" in graph["turb.cli.validate"]  # imported inside a function
    assert "turb.io.exr" in graph["turb.io.images"] and "turb.io.atomic" in graph["turb.io.images"]
    assert "turb._errors" in graph["turb.cli"] and "turb.dataset.run" in graph["turb.dataset"]
    assert "turb.cli" in graph["turb.__main__"]
    # ... and no module reaches itself through them
    assert _cycles(graph) == []


def _payload(tag):
    """64 KiB whose every byte follows from its first line: a file made of parts of two
    payloads, or cut short, does not check."""
    import hashlib
    head = f"{tag}\n".encode()
    return head + hashlib.sha256(head).digest() * 2048


def _check_payload(data):
    tag = data.split(b"\n", 1)[0].decode()
    assert data == _payload(tag), f"a mixed or partial file (first line {tag!r}, {len(data)} bytes)"
    return tag


_WRITER = """
import sys
from turb.io.atomic import write_bytes
sys.path.insert(0, {here!r})
from test_house import _payload
for i in range({n}):
    write_bytes({same!r}, _payload("proc{k}-%d" % i))
    write_bytes({own!r}, _payload("proc{k}-own-%d" % i))
"""


def test_two_atomic_writers_in_one_folder_never_collide(tmp_path):
    """Writers sharing a folder, threads of one process and two other processes, writing
    one destination and each their own: no writer fails, a reader only ever sees complete
    files, each destination ends as one writer's complete bytes, and no temporary file is
    left. (With the fixed name path + ".tmp" two writers of one destination truncate each
    other's file and the second rename fails: FileNotFoundError.)"""
    import threading

    from turb.io.atomic import write_bytes
    same = str(tmp_path / "same.bin")
    n = 150
    here = os.path.dirname(os.path.abspath(__file__))
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER.format(here=here, n=n, same=same, k=k,
                                                                    own=str(tmp_path / f"proc{k}.bin"))])
             for k in range(2)]
    errors, seen = [], set()
    stop = threading.Event()

    def writer(t):
        try:
            for i in range(n):
                write_bytes(same, _payload(f"thread{t}-{i}"))
                write_bytes(str(tmp_path / f"thread{t}.bin"), _payload(f"thread{t}-own-{i}"))
        except BaseException as e:  # noqa: B902
            errors.append(e)

    def reader():
        while not stop.is_set():
            try:
                with open(same, "rb") as fh:
                    seen.add(_check_payload(fh.read()))
            except FileNotFoundError:
                pass
            except BaseException as e:  # noqa: B902
                errors.append(e)
                return

    threads = [threading.Thread(target=writer, args=(t,)) for t in range(3)]
    rd = threading.Thread(target=reader)
    rd.start()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    rcs = [p.wait(timeout=120) for p in procs]
    stop.set()
    rd.join()
    assert not errors, errors
    assert rcs == [0, 0]
    assert len(seen) > 1  # the reader did see the writers at work
    with open(same, "rb") as fh:
        assert _check_payload(fh.read()).split("-")[0] in {"thread0", "thread1", "thread2", "proc0", "proc1"}
    for w in ("thread0", "thread1", "thread2", "proc0", "proc1"):
        with open(tmp_path / f"{w}.bin", "rb") as fh:
            assert _check_payload(fh.read()) == f"{w}-own-{n - 1}"
    assert sorted(os.listdir(tmp_path)) == sorted(["same.bin"] + [f"{w}.bin" for w in (
        "thread0", "thread1", "thread2", "proc0", "proc1")])


def test_cli_is_one_module_per_subcommand():
    import argparse

    from turb import cli
    names = [m.__name__.rpartition(".")[2] for m in cli.SUBCOMMANDS]
    assert names == ["render", "video", "validate", "info", "plot_correlation", "dataset", "devices", "demo"]
    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == [n.replace("_", "-") for n in names]
    for m, (name, p) in zip(cli.SUBCOMMANDS, sub.choices.items()):
        assert p.get_default("func") is m.run, name


def test_the_turb_command_and_python_m_turb_run_the_cli():
    from importlib.metadata import entry_points

    from turb import cli
    eps = entry_points()
    eps = eps.select(group="console_scripts") if hasattr(eps, "select") else eps["console_scripts"]
    ep = next(e for e in eps if e.name == "turb")
    assert ep.value == "turb.cli:main" and ep.load() is cli.main
    for cmd in ([sys.executable, "-m", "turb"], [os.path.join(os.path.dirname(sys.executable), "turb")]):
        r = subprocess.run(cmd + ["info", "--preset", "fig12", "--json"], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["sigma_px"] == turb.preset("fig12").sigma_px  # the JSON float round-trips
