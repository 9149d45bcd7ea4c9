"""The process cache of two-range tables (libturb/src/physics/correlation_depth.c).

A table taken from the cache must give the bits that a fresh computation gives, and
scenes that differ in a single Cn² profile sample or in the outer scale must not be
confused. The reference is the same calls in a fresh Python process, whose cache is empty.
"""

import json
import subprocess
import sys

import numpy as np

import turb  # noqa: F401  (the module under test, imported by the calls)

# Scene i of SCENES; the calls print float.hex of every value, so the comparison is bit for bit.
CALLS = r"""
import json, sys
import numpy as np
import turb  # noqa: F401  (the module under test, imported by the calls)

def scene(i):
    kw = dict(distance=1000.0, focal_length=0.3, aperture=0.05, pixel_pitch=5e-6, outer_scale=0.2)
    prof = np.linspace(1e-14, 4e-14, 9)
    if i == 0:
        return turb.Params(cn2=1e-14, **kw)
    if i == 1:
        return turb.Params(cn2=0.0, cn2_profile=prof, **kw)
    if i == 2:  # one sample of the profile differs
        prof = prof.copy()
        prof[4] *= 1.5
        return turb.Params(cn2=0.0, cn2_profile=prof, **kw)
    kw["outer_scale"] = 0.4  # another rho
    return turb.Params(cn2=1e-14, **kw)

def values(i):
    p = scene(i)
    k = np.array([0.02, 0.3, 1.1])
    S = turb.depth_spectrum(p, k, np.full(3, 300.0), np.full(3, 1000.0))
    b = turb.depth_covariance(p, [0.0, 2.0], [300.0, 300.0], [1000.0, 1000.0])
    return [float(v).hex() for v in np.concatenate([S, b[0], b[1]])]

order = [int(a) for a in sys.argv[1:]]
print(json.dumps({str(i): values(i) for i in order}))
"""


def run_fresh(order):
    out = subprocess.run([sys.executable, "-c", CALLS] + [str(i) for i in order], check=True, capture_output=True,
                         text=True, timeout=300)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_cached_tables_equal_fresh_ones_and_keys_are_not_confused():
    """Scenes 0..3 computed in one process in order, then again (every table a cache hit),
    against the scenes computed in a fresh process in the reverse order: equal bit for bit. Scenes that
    differ only in one profile sample or in rho give different values (a cache keyed on
    less would return the first scene's table)."""
    ns = {}
    exec(compile(CALLS.split("order = ")[0], "calls", "exec"), ns)
    first = {i: ns["values"](i) for i in range(4)}
    again = {i: ns["values"](i) for i in (3, 2, 1, 0)}
    assert first == again
    # a fresh process computes the scenes in the reverse order: a cache that confused two
    # scenes would hand the later one the earlier one's table, so the two orders would differ
    fresh = run_fresh([3, 2, 1, 0])
    for i in range(4):
        assert fresh[str(i)] == first[i], f"scene {i}: cached values differ from a fresh process's"
    assert first[1] != first[2] and first[0] != first[3] and first[0] != first[1]
    # the differences are the physics', not rounding: a 1.5x sample changes S by more than 1e-3
    s1 = np.array([float.fromhex(v) for v in first[1]])
    s2 = np.array([float.fromhex(v) for v in first[2]])
    assert np.max(np.abs(s2 / s1 - 1)) > 1e-3
