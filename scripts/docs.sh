#!/usr/bin/env bash
# Builds the API reference into build/docs/ (not committed):
#   build/docs/c/index.html       the C API, from the comments of libturb/include/*.h (Doxygen;
#                                 scripts/doxygen_filter.py reads the plain comments as Doxygen's)
#   build/docs/python/index.html  the Python package, from its numpydoc docstrings (pdoc)
# Fails when either tool warns (an unknown command, a broken reference, a docstring pdoc
# cannot parse), so the reference cannot rot unnoticed. tests/python/test_house.py runs it.
#   PYTHON   the Python whose installed turb is documented (default: python3)
#   scripts/docs.sh [OUT]   OUT defaults to build/docs
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
OUT=${1:-build/docs}
say() { printf '\033[1m[docs]\033[0m %s\n' "$*"; }
command -v doxygen >/dev/null || { echo "[docs] doxygen not found: scripts/setup.sh installs it" >&2; exit 1; }
"$PYTHON" -c "import pdoc" 2>/dev/null || { echo "[docs] pdoc not found in $PYTHON: scripts/setup.sh installs it" >&2; exit 1; }
rm -rf "$OUT/c" "$OUT/python"
mkdir -p "$OUT"
log="$OUT/warnings.log"
: >"$log"

say "C API (Doxygen) -> $OUT/c"
version=$(sed -n 's/^project(turb VERSION \([0-9.]*\).*/\1/p' CMakeLists.txt)
doxygen - >/dev/null <<DOX
PROJECT_NAME           = libturb
PROJECT_NUMBER         = $version
PROJECT_BRIEF          = "Images through atmospheric turbulence (Schwartzman et al., ICCP 2017)"
OUTPUT_DIRECTORY       = $OUT
HTML_OUTPUT            = c
GENERATE_HTML          = YES
GENERATE_LATEX         = NO
INPUT                  = libturb/include
RECURSIVE              = YES
FILE_PATTERNS          = *.h
INPUT_FILTER           = "$PYTHON scripts/doxygen_filter.py"
OPTIMIZE_OUTPUT_FOR_C  = YES
EXTRACT_ALL            = YES
EXTRACT_STATIC         = YES
TYPEDEF_HIDES_STRUCT   = YES
ENABLE_PREPROCESSING   = YES
MACRO_EXPANSION        = YES
EXPAND_ONLY_PREDEF     = YES
PREDEFINED             = TURB_API=
MARKDOWN_SUPPORT       = NO
AUTOLINK_SUPPORT       = YES
SOURCE_BROWSER         = NO
HAVE_DOT               = NO
CLASS_GRAPH            = NO
DIRECTORY_GRAPH        = NO
QUIET                  = YES
WARNINGS               = YES
WARN_IF_UNDOCUMENTED   = NO
WARN_IF_DOC_ERROR      = YES
WARN_NO_PARAMDOC       = NO
WARN_LOGFILE           = $log
DOX
if [ -s "$log" ]; then
  cat "$log" >&2
  echo "[docs] Doxygen warned (above)" >&2
  exit 1
fi

say "Python API (pdoc) -> $OUT/python"
"$PYTHON" - "$OUT/python" <<'PY'
import importlib.util
import pathlib
import sys
import warnings

warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    import pdoc
    import pdoc.render
    pdoc.render.configure(docformat="numpy", show_source=False)
    # turb's __all__ lists the core API; the dataset engine and the file I/O are
    # public packages of their own (turb.io where this tree has it)
    modules = ["turb"] + [m for m in ("turb.dataset", "turb.io") if importlib.util.find_spec(m)]
    pdoc.pdoc(*modules, output_directory=pathlib.Path(sys.argv[1]))
bad = [w for w in caught if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning))
       or "pdoc" in (w.filename or "")]
for w in bad:
    print(f"{w.filename}:{w.lineno}: {w.category.__name__}: {w.message}", file=sys.stderr)
if bad:
    sys.exit("[docs] pdoc warned (above)")
PY
say "done: $OUT/c/index.html, $OUT/python/index.html"
