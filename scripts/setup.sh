#!/usr/bin/env bash
# Installs everything libturb needs and builds/installs it. Idempotent: each
# step is skipped when its result is already there. Used by demo.sh and test.sh.
#   PYTHON   the Python to install into (default: python3)
#   PREFIX   where the C library, header, CMake config and turb.pc go (default /usr/local)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
PREFIX=${PREFIX:-/usr/local}
say() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }

# 1. System packages (Debian 12): OpenCL on the CPU (PoCL), its ICD loader and
#    headers, clFFT, OpenEXR, pybind11, the build tools; for the tests valgrind
#    and clang with its libFuzzer runtime. FFTW (GPL-2+) for the host FFT backend:
#    this build links it (-DTURB_WITH_FFTW=ON below), so the libturb it installs
#    is GPL; drop that flag for an MIT build (clFFT only). KissFFT (BSD-3): the
#    FFT benchmark's permissive comparison row only. Doxygen: the C API reference
#    that scripts/docs.sh builds and the test suite checks for warnings.
DEB_PKGS="pocl-opencl-icd ocl-icd-opencl-dev opencl-headers libclfft-dev libopenexr-dev pybind11-dev clinfo cmake ninja-build pkg-config g++ gcc valgrind clang libclang-rt-14-dev libfftw3-dev libkissfft-dev doxygen"
missing=""
for p in $DEB_PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  say "installing Debian packages:$missing"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
else
  say "Debian packages present"
fi

# 2. Python packages: build requirements, the test/plot dependencies (pytest-xdist: test.sh
#    runs pytest on every core) and pdoc (the Python API reference of scripts/docs.sh,
#    checked by the test suite).
PY_PKGS="numpy scipy mpmath pytest pytest-xdist hypothesis matplotlib pillow tifffile pypng scikit-build-core pybind11 pyopencl openexr av dask distributed pyarrow webdataset lmdb pdoc"
if ! "$PYTHON" - <<'PY' 2>/dev/null
import importlib
for m in ("numpy", "scipy", "mpmath", "pytest", "xdist", "hypothesis", "matplotlib", "PIL", "tifffile", "png",
          "scikit_build_core", "pybind11", "pyopencl", "OpenEXR",
          "av", "dask", "distributed", "pyarrow", "webdataset", "lmdb", "pdoc"):
    importlib.import_module(m)
PY
then
  say "installing Python packages: $PY_PKGS"
  "$PYTHON" -m pip install -q --disable-pip-version-check $PY_PKGS
else
  say "Python packages present"
fi

# 3. The C library: build, then install with its CMake package config and turb.pc.
say "building the C library (build/c)"
cmake -S . -B build/c -G Ninja -DCMAKE_BUILD_TYPE=Release -DTURB_WITH_FFTW=ON -DCMAKE_INSTALL_PREFIX="$PREFIX" >/dev/null
cmake --build build/c
say "installing the C library into $PREFIX"
cmake --install build/c >/dev/null
[ "$(id -u)" -eq 0 ] && ldconfig || true

# 4. The Python package (pybind11 module through scikit-build-core).
say "installing the Python package turb into $("$PYTHON" -c 'import sys; print(sys.prefix)')"
"$PYTHON" -m pip install -q --disable-pip-version-check --no-build-isolation -C cmake.define.TURB_WITH_FFTW=ON . 
say "done"
