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
    sim = turb.Simulator(turb.preset("fig10"), (64, 80), context=ctx, geometry="paper")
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
    sim = turb.Simulator(turb.preset("fig10"), (40, 30), context=ctx, seed=3, geometry="paper")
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
    sim = turb.Simulator(turb.preset("fig10"), (16, 16), context=ctx, geometry="paper")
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


def test_api_reference_builds_without_warnings(tmp_path):
    """scripts/docs.sh builds the C reference (Doxygen, from the header's comments) and
    the Python one (pdoc, from the docstrings) and fails on any warning of either."""
    env = dict(os.environ, PYTHON=sys.executable)
    out = tmp_path / "docs"
    r = subprocess.run([os.path.join(ROOT, "scripts", "docs.sh"), str(out)], capture_output=True, text=True,
                       env=env, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    c = (out / "c" / "turb_8h.html").read_text()
    # the header's plain comments became the functions' documentation
    assert "turb_plan_create" in c and "Precomputes everything frames need" in c
    py = (out / "python" / "turb.html").read_text()
    assert "Simulator" in py and "covariance_error" in py


def test_doxygen_filter_reads_the_house_comments():
    """The filter of scripts/docs.sh: a comment right before code documents it, a comment
    after code documents that member, a comment followed by a blank line is a heading
    and stays plain, and the comments' maths (\\int, @) is literal text."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        from doxygen_filter import filtered
    finally:
        sys.path.pop(0)
    src = ("/* The file. */\n#include <x.h>\n\n/* ==== Section ==== */\n\n"
           "/* Does f: \\int g @ 0 for <name>.cl, #a, 50%. */\nint f(void);\n"
           "typedef struct s {\n    int a; /* the a,\n              over two lines */\n} s;\n")
    got = filtered(src).split("\n")
    assert got[0] == "/** @file The file. */"
    assert got[3] == "/* ==== Section ==== */"
    assert got[5] == "/** Does f: \\\\int g \\@ 0 for \\<name\\>.cl, \\#a, 50\\%. */"
    assert got[8] == "    int a; /**< the a,"
    assert got[9] == "              over two lines */"
    assert filtered("int x; /* a */\n") == "int x; /**< a */\n"


# The defaults as the README states them (its "Defaults" paragraph); every other doc
# that names a default of one of these keys must agree.
def _readme_defaults():
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    m = re.search(r"\*\*Defaults\*\*(.*?)\n\n", text, re.S)
    assert m, "README.md lost its **Defaults** paragraph"
    para = m.group(1).replace("\n", " ")
    found = dict(re.findall(r'`(\w+)=("[^"]*"|[-+.\w]+)`', para))
    warp = re.search(r'warp `"(\w+)"`', para)
    assert warp, "the README's Defaults paragraph lost the warp"
    found["warp"] = f'"{warp.group(1)}"'
    return found


def _c_opts_defaults(tmp_path):
    """turb_opts_default as a separate C program sees it, in the header's enum names."""
    src = tmp_path / "defaults.c"
    src.write_text(r"""
#include <stdio.h>
#include <turb.h>
int main(void) {
    turb_opts o;
    turb_opts_default(&o);
    printf("method=%s\n", o.method == TURB_METHOD_EXACT ? "exact" : o.method == TURB_METHOD_PAPER ? "paper"
           : o.method == TURB_METHOD_SINGLE_GRID ? "single_grid" : "?");
    printf("blur=%s\n", o.blur == TURB_BLUR_AUTO ? "auto" : o.blur == TURB_BLUR_NONE ? "none"
           : o.blur == TURB_BLUR_MEAN ? "mean" : o.blur == TURB_BLUR_RANDOM ? "random" : "?");
    printf("geometry=%s\n", o.geometry == TURB_GEOMETRY_PAPER ? "paper"
           : o.geometry == TURB_GEOMETRY_SPHERICAL ? "spherical" : "?");
    printf("tolerance=%.17g\nframe_rate=%.17g\nboiling=%.17g\n", o.tolerance, o.frame_rate, o.boiling);
    printf("wind=%s\nn_layers=%d\n", o.wind ? "set" : "None", o.n_layers);
    return 0;
}
""")
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "turb"], capture_output=True, text=True)
    assert flags.returncode == 0, "turb.pc not installed: " + flags.stderr
    exe = str(tmp_path / "defaults")
    cc = subprocess.run(["cc", str(src), *flags.stdout.split(), "-o", exe], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    r = subprocess.run([exe], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return dict(line.split("=", 1) for line in r.stdout.split())


def test_documented_defaults_agree_with_the_code(tmp_path, ctx):
    import inspect
    doc = _readme_defaults()
    assert set(doc) >= {"method", "tolerance", "blur", "geometry", "wind", "frame_rate", "layers", "boiling",
                        "warp", "fft"}, doc
    sim_sig = inspect.signature(turb.Simulator.__init__).parameters
    def same(code_value, doc_value):
        if isinstance(code_value, float):
            return code_value == float(doc_value)
        return repr(code_value).replace("'", '"') == doc_value

    for key in ("method", "tolerance", "blur", "geometry", "wind", "frame_rate", "layers", "boiling"):
        assert same(sim_sig[key].default, doc[key]), (key, doc[key], sim_sig[key].default)
    for fn in (turb.Simulator.render, turb.Simulator.frames, turb.warp):
        assert inspect.signature(fn).parameters["method"].default == doc["warp"].strip('"'), fn
    for fn in (turb.correlation, turb.spectrum, turb.layers, turb.space_time_correlation, turb.correlation_table):
        assert inspect.signature(fn).parameters["geometry"].default == doc["geometry"].strip('"'), fn
    # the C library's own defaults, read by a separate C program
    c = _c_opts_defaults(tmp_path)
    for key in ("method", "blur", "geometry"):
        assert c[key] == doc[key].strip('"'), (key, c[key], doc[key])
    for key in ("tolerance", "frame_rate", "boiling"):
        assert float(c[key]) == float(doc[key]), (key, c[key], doc[key])
    assert c["wind"] == doc["wind"] == "None"
    # layers=None is 4 layers, in C (n_layers 0) and in a plan
    assert c["n_layers"] == "0" and doc["layers"] == "None"
    sim = turb.Simulator(turb.preset("fig10"), (32, 32), context=ctx, wind=(0.15, 0.0), geometry="paper")
    assert len(sim.layers) == 4
    assert "(4 layers)" in open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    # fft: no choice (and no TURB_FFT) is the "auto" choice
    assert doc["fft"] == '"auto"'
    env_fft = os.environ.pop("TURB_FFT", None)
    try:
        assert turb.Context().fft == turb.Context(fft="auto").fft
    finally:
        if env_fft is not None:
            os.environ["TURB_FFT"] = env_fft
    # every doc that calls a value of one of these keys the default agrees
    claims = [re.compile(r'`(\w+)="(\w+)"`\)?,? \(?(?:the )?default\b'),
              re.compile(r'\bdefault(?: is| =|:)? \(?`(\w+)="(\w+)"`')]
    checked = 0
    for name in ["README.md"] + sorted("docs/" + f for f in os.listdir(os.path.join(ROOT, "docs"))
                                      if f.endswith(".md")):
        text = open(os.path.join(ROOT, name), encoding="utf-8").read().replace("\n", " ")
        for rx in claims:
            for key, value in rx.findall(text):
                if key in doc:
                    assert f'"{value}"' == doc[key], (name, key, value, doc[key])
                    checked += 1
    assert checked >= 5, checked
    # the geometry's own docs say which one is the default
    geo = open(os.path.join(ROOT, "docs", "geometry.md"), encoding="utf-8").read()
    assert re.search(r"`geometry=\"spherical\"`, the default", geo) and "stays the default" not in geo
    corr = open(os.path.join(ROOT, "docs", "correlation.md"), encoding="utf-8").read()
    assert "the default TURB_GEOMETRY_SPHERICAL" in corr and "TURB_GEOMETRY_PAPER, the default" not in corr


def test_doc_links_resolve():
    """Every relative link and image of the README, CONTRIBUTING.md and docs/*.md names a
    file of the tree (a moved section must not leave a dangling link behind)."""
    docs = ["README.md", "CONTRIBUTING.md"] + ["docs/" + f for f in os.listdir(os.path.join(ROOT, "docs"))
                                              if f.endswith(".md")]
    link = re.compile(r"\]\(([^)\s]+)\)")
    seen = 0
    for name in docs:
        base = os.path.dirname(os.path.join(ROOT, name))
        for target in link.findall(open(os.path.join(ROOT, name), encoding="utf-8").read()):
            if re.match(r"[a-z]+:", target) or target.startswith("#") or not re.search(r"[./]", target):
                continue  # a URL, an anchor, or maths such as [x](Ks)
            path = os.path.normpath(os.path.join(base, target.split("#")[0]))
            assert os.path.exists(path), f"{name}: link {target} -> {path} does not exist"
            seen += 1
    assert seen >= 20, seen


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
    """In a fresh interpreter: CPython 3.11's AST constructor can fail in a long-lived
    process with "AST constructor recursion depth mismatch" (CPython gh-106905), seen
    once in a full pytest run; the check itself is _no_import_cycle."""
    here = os.path.dirname(os.path.abspath(__file__))
    code = f"import sys; sys.path.insert(0, {here!r}); import test_house; test_house._no_import_cycle()"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-4000:]


def _no_import_cycle():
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


def test_no_comment_or_doc_cites_an_issue_number():
    """Comments and docs say why (the equation, the source, the doc), never which issue asked
    for a line: an issue number means nothing to a reader of the tree."""
    cite = re.compile(r"\bissues? #?\d+|\bissue #\d+", re.I)
    exts = (".py", ".c", ".h", ".cl", ".cpp", ".sh", ".md", ".txt", ".cmake", ".in")
    files = ["README.md", "CONTRIBUTING.md", "CMakeLists.txt"]
    for top in ("python", "libturb", "kernels", "tests", "bench", "scripts", "docs", "cmake"):
        for d, dirs, names in os.walk(os.path.join(ROOT, top)):
            dirs[:] = [x for x in dirs if x not in ("__pycache__", "regressions")]
            files += [os.path.relpath(os.path.join(d, n), ROOT) for n in names if n.endswith(exts)]
    found = []
    for name in files:
        with open(os.path.join(ROOT, name), encoding="utf-8", errors="replace") as f:
            for i, line in enumerate(f, 1):
                if cite.search(line):
                    found.append(f"{name}:{i}: {line.strip()}")
    assert len(files) > 100 and not found, "\n".join(found)


def test_kernel_names_start_with_their_file_stem():
    """One naming rule for the OpenCL kernels: kernels/<stem>.cl defines only <stem>_* kernels,
    so a kernel named in a launch failure says which file it lives in."""
    bad = []
    kdir = os.path.join(ROOT, "kernels")
    for f in sorted(os.listdir(kdir)):
        if not f.endswith(".cl"):
            continue
        stem = f[:-3]
        src = re.sub(r"/\*.*?\*/", "", open(os.path.join(kdir, f)).read(), flags=re.S)
        names = re.findall(r"__kernel\s+(?:__attribute__\(\(.*?\)\)\s*)?void\s+([a-z_0-9]+)\s*\(", src, flags=re.S)
        assert names and len(names) == src.count("__kernel"), (f, names)
        bad += [f"{f}: {n}" for n in names if not n.startswith(stem + "_")]
    assert not bad, bad
