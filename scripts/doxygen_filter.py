#!/usr/bin/env python3
r"""Doxygen INPUT_FILTER for the public headers (scripts/docs.sh).

The headers document every declaration with plain C comments, and that stays the
house style: the filter turns them into Doxygen comments on the fly, so the
header itself carries no markup.
- The file's first comment becomes the file's documentation (``/** @file``).
- A comment block that ends on the line right before code documents that code
  (``/**``); a block followed by a blank line is a section heading and stays a
  plain comment.
- A comment after code on the same line documents that member (``/**<``).
- Inside comments, ``\ @ < > & # % $`` are literal text (the comments write maths such as
  ``\int`` and paths such as ``<name>.cl``), so they are escaped from Doxygen's parser.

Usage (by Doxygen): doxygen_filter.py FILE; writes the filtered text to stdout."""
import re
import sys

START = re.compile(r"/\*(?![*!])")


def literal(s):
    # Doxygen's escapes for the characters it would read as commands, HTML tags
    # (kernels/<name>.cl), links (#name) or link suppression (%name)
    s = s.replace("\\", "\\\\")
    for c in "@<>&#%$":
        s = s.replace(c, "\\" + c)
    return s


def filtered(text):
    lines = text.split("\n")
    out = list(lines)
    first = True
    i = 0
    while i < len(lines):
        line = lines[i]
        m = START.search(line)
        if not m or "//" in line[: m.start()] or line.count('"', 0, m.start()) % 2:
            i += 1
            continue
        end = i
        while "*/" not in lines[end][(m.end() if end == i else 0):]:
            end += 1
        before = line[: m.start()]
        stop = lines[end].index("*/", m.end() if end == i else 0)
        if end == i:
            line = line[: m.end()] + literal(line[m.end():stop]) + line[stop:]
        else:
            line = line[: m.end()] + literal(line[m.end():])
            for j in range(i + 1, end):
                out[j] = literal(lines[j])
            out[end] = literal(lines[end][:stop]) + lines[end][stop:]
        if before.strip():
            out[i] = before + "/**<" + line[m.end():]
        elif first:
            out[i] = before + "/** @file" + line[m.end():]
        elif end + 1 < len(lines) and lines[end + 1].strip():
            out[i] = before + "/**" + line[m.end():]
        first = False
        i = end + 1
    return "\n".join(out)


if __name__ == "__main__":
    with open(sys.argv[1], encoding="utf-8") as f:
        sys.stdout.write(filtered(f.read()))
