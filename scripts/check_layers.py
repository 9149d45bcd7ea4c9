#!/usr/bin/env python3
"""Checks the house rules of libturb/src that a compiler does not:

1. no cycle of symbol references between the library's object files (data flows
   forward: no module calls back into a module that calls it);
2. the folders are layers, in the order of LAYERS: an object calls, and a source
   file includes, only what its own folder or a lower one defines (nothing below
   reaches up);
3. physics/ is host only: none of its files includes an OpenCL header, directly
   or through the headers it includes;
4. no source file over the line budget.

Usage: scripts/check_layers.py BUILD_DIR [--max-lines N]. Reads the objects with
`nm`; exits 1 and names the cycle or file on failure."""
import argparse
import glob
import os
import re
import subprocess
import sys


# Lowest first. core/ is the base (errors, hooks, launch, the context); physics/
# uses only core/errors.h of it (rule 3 keeps OpenCL out).
LAYERS = ["core", "physics", "fft", "io", "synthesis", "imaging", "plan"]
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]', re.M)


def includes(path):
    return [(kind == "<", name) for kind, name in INCLUDE.findall(open(path).read())]


def opencl_chain(src_root, path, seen=()):
    """The include chain by which path reaches an OpenCL header, or None."""
    for system, name in includes(path):
        if system and name.startswith("CL/"):
            return [name]
        if not system:
            h = os.path.join(src_root, name)
            if os.path.exists(h) and h not in seen:
                chain = opencl_chain(src_root, h, seen + (h,))
                if chain:
                    return [name] + chain
    return None


def symbols(obj):
    out = subprocess.run(["nm", "-P", obj], check=True, capture_output=True, text=True).stdout
    defined, undefined = set(), set()
    for line in out.splitlines():
        parts = line.split()
        if len(parts) < 2:
            continue
        name, kind = parts[0], parts[1]
        if kind == "U":
            undefined.add(name)
        elif kind.isupper():
            defined.add(name)
    return defined, undefined


def find_cycle(graph):
    """A cycle in the directed graph {node: set(nodes)} as a list, or None."""
    colour, stack = {}, []

    def visit(n):
        colour[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if colour.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in colour:
                c = visit(m)
                if c:
                    return c
        stack.pop()
        colour[n] = 2
        return None

    for n in sorted(graph):
        if n not in colour:
            c = visit(n)
            if c:
                return c
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("build_dir")
    ap.add_argument("--max-lines", type=int, default=700)
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    src_root = os.path.join(root, "libturb", "src")
    # the library's objects (CMakeLists.txt compiles them once, as turb_objects; turb.dir: older builds)
    obj_root = os.path.join(a.build_dir, "CMakeFiles", "turb_objects.dir", "libturb", "src")
    if not os.path.isdir(obj_root):
        obj_root = os.path.join(a.build_dir, "CMakeFiles", "turb.dir", "libturb", "src")
    objs = sorted(glob.glob(os.path.join(obj_root, "*", "*.o")))
    if not objs:
        sys.exit(f"no object files under {obj_root}")
    name = {o: os.path.relpath(o, obj_root).replace(".c.o", ".c") for o in objs}
    defs, undefs = {}, {}
    for o in objs:
        defs[o], undefs[o] = symbols(o)
    owner = {s: o for o in objs for s in defs[o]}
    graph = {name[o]: {name[owner[s]] for s in undefs[o] if s in owner and owner[s] != o} for o in objs}
    bad = 0
    cycle = find_cycle(graph)
    if cycle:
        print("cycle of symbol references: " + " -> ".join(cycle))
        bad = 1
    rank = {d: i for i, d in enumerate(LAYERS)}

    def layer(rel):
        return rel.split("/")[0]

    stray = [os.path.relpath(f, src_root) for f in glob.glob(os.path.join(src_root, "*.[ch]"))]
    stray += [os.path.relpath(f, src_root) for f in glob.glob(os.path.join(src_root, "*", "*.[ch]"))
              if layer(os.path.relpath(f, src_root)) not in rank]
    for f in sorted(stray):
        print(f"libturb/src/{f}: outside the layer folders {LAYERS}")
        bad = 1
    for a_name, callees in sorted(graph.items()):
        for b_name in sorted(callees):
            if rank.get(layer(b_name), -1) > rank.get(layer(a_name), -1):
                print(f"layer order: {a_name} calls up into {b_name}")
                bad = 1
    sources = sorted(glob.glob(os.path.join(src_root, "*", "*.[ch]")))
    for src in sources:
        rel = os.path.relpath(src, src_root)
        for system, inc in includes(src):
            if system or "/" not in inc:
                continue
            if rank.get(layer(inc), 99) > rank.get(layer(rel), -1):
                print(f"layer order: {rel} includes {inc} from a higher layer")
                bad = 1
        if layer(rel) == "physics":
            chain = opencl_chain(src_root, src)
            if chain:
                print(f"physics is host only: {rel} includes " + " -> ".join(chain))
                bad = 1
    for src in sources:
        n = sum(1 for _ in open(src))
        if n > a.max_lines:
            print(f"{os.path.relpath(src, root)}: {n} lines (budget {a.max_lines})")
            bad = 1
    if not bad:
        print(f"{len(objs)} objects in {len(LAYERS)} layers ({' < '.join(LAYERS)}): no cycle of symbol references, "
              f"no call or include up a layer, no OpenCL header in physics/, every file within {a.max_lines} lines")
    return bad


if __name__ == "__main__":
    sys.exit(main())
