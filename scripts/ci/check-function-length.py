#!/usr/bin/env python3
"""Fails if a production function of the workspace is longer than 120 lines (CODE_STYLE.md).
A hot loop may be longer if its doc comment says why it is one function, with the words
"one function:" in it. Test code (files under tests/, `#[cfg(test)]` modules) is not counted.
Usage: scripts/ci/check-function-length.py [REPO_ROOT] [--limit N]"""

import os
import re
import sys

FN = re.compile(r"^(\s*)(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+\"[^\"]*\"\s+)?fn\s+([A-Za-z_][A-Za-z0-9_]*)")


def code_only(line):
    """The line without its // comment and string contents (for brace counting)."""
    out, i, n, in_str = [], 0, len(line), False
    while i < n:
        c = line[i]
        if in_str:
            if c == "\\":
                i += 2
                continue
            if c == '"':
                in_str = False
            i += 1
            continue
        if c == '"':
            in_str = True
        elif line.startswith("//", i):
            break
        elif c == "'" and i + 2 < n and line[i + 2] == "'":
            i += 3
            continue
        else:
            out.append(c)
        i += 1
    return "".join(out)


def functions(path):
    """(name, first line, length, doc) of every function with a body outside test modules."""
    with open(path, encoding="utf-8") as f:
        lines = f.read().split("\n")
    out, i, n = [], 0, len(lines)
    test_depth = None  # brace depth at which a #[cfg(test)] module started
    depth = 0
    pending_test = False
    while i < n:
        line = lines[i]
        stripped = line.strip()
        if stripped.startswith("#[cfg(test)]"):
            pending_test = True
        m = FN.match(line)
        if m and test_depth is None and not pending_test:
            # find the body: first '{' before a ';' at depth 0 of the signature
            # The body's `{` comes before any `;` outside brackets (a `;` inside `[T; N]` in
            # the signature is not the end of a declaration).
            j, nest, body_start, ended = i, 0, None, False
            while j < n and body_start is None and not ended:
                for ch in code_only(lines[j]):
                    if ch in "([":
                        nest += 1
                    elif ch in ")]":
                        nest -= 1
                    elif ch == "{" and nest == 0:
                        body_start = j
                        break
                    elif ch == ";" and nest == 0:
                        ended = True
                        break
                j += 1
            if body_start is not None:
                d, end = 0, None
                for jj in range(body_start, n):
                    code = code_only(lines[jj])
                    if jj == body_start:
                        code = code[code.find("{"):]
                    d += code.count("{") - code.count("}")
                    if d <= 0:
                        end = jj
                        break
                if end is not None:
                    doc, k = [], i - 1
                    while k >= 0 and (lines[k].strip().startswith("///") or lines[k].strip().startswith("#[")):
                        doc.append(lines[k])
                        k -= 1
                    out.append((m.group(8), i + 1, end - i + 1, "\n".join(doc)))
        code = code_only(line)
        opened = code.count("{")
        if pending_test and opened:
            test_depth = depth
            pending_test = False
        elif pending_test and stripped and not stripped.startswith("#") and not opened and stripped.endswith(";"):
            pending_test = False
        depth += opened - code.count("}")
        if test_depth is not None and depth <= test_depth:
            test_depth = None
        i += 1
    return out


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    limit = 120
    if "--limit" in sys.argv:
        limit = int(sys.argv[sys.argv.index("--limit") + 1])
        args = [a for a in args if a != str(limit)]
    root = args[0] if args else os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    long_fns, hot = [], []
    for dirpath, dirnames, files in os.walk(root):
        dirnames[:] = [d for d in dirnames if d not in ("target", ".git", ".venv", "node_modules", "tests", "benches", "examples", "vendor")]
        for f in files:
            if not f.endswith(".rs") or f == "tests.rs":
                continue
            path = os.path.join(dirpath, f)
            for name, line, length, doc in functions(path):
                if length > limit:
                    where = f"{os.path.relpath(path, root)}:{line}: fn {name} ({length} lines)"
                    (hot if "one function:" in doc else long_fns).append(where)
    for h in hot:
        print(f"hot loop, one function (said why): {h}")
    for l in long_fns:
        print(f"too long: {l}")
    print(f"functions over {limit} lines: {len(long_fns)} (and {len(hot)} hot loops that say why)")
    return 1 if long_fns else 0


if __name__ == "__main__":
    sys.exit(main())
