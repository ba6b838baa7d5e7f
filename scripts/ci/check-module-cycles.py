#!/usr/bin/env python3
"""Fails if two top-level modules of a workspace crate import each other, directly or through
other modules (a cycle in the module graph). Reads the `crate::<module>` paths (in `use` lines
and inline) and, in a top-level module's own file, `super::<module>` paths; comments and
string literals are skipped. Usage: scripts/ci/check-module-cycles.py [REPO_ROOT]
Exit 0: no cycle; 1: cycles found (each printed with the lines that close it)."""

import os
import re
import sys

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"


def strip_comments_and_strings(text):
    """Removes // and /* */ comments and string/char literals, keeping line breaks."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif c == "r" and re.match(r'r#*"', text[i:i + 10]) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'r(#*)"', text[i:])
            end = '"' + m.group(1)
            j = text.find(end, i + len(m.group(0)))
            j = n if j < 0 else j + len(end)
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append("\n" * text.count("\n", i, j))
            i = j + 1
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:i + 4] if text[i + 1:i + 2] != "\\" else text[i:i + 12]):
            m = re.match(r"'(\\u\{[0-9a-fA-F]+\}|\\.|[^\\'])'", text[i:])
            i += len(m.group(0)) if m else 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def group_heads(body):
    """Top-level names of a `{a::b, c, d::{e}}` use group."""
    heads, depth, cur = [], 0, ""
    for ch in body:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if depth == 0 and ch == ",":
            heads.append(cur)
            cur = ""
        elif depth == 0 or ch not in "{}":
            cur += ch if depth == 0 else ""
    heads.append(cur)
    return [h.strip().split("::")[0].strip() for h in heads if h.strip()]


def references(text, top_level_file):
    """(module, line) for each crate-level module the text refers to."""
    refs = []
    prefixes = ["crate"] + (["super"] if top_level_file else [])
    for lineno, line in enumerate(text.splitlines(), 1):
        for p in prefixes:
            for m in re.finditer(rf"\b{p}::(\{{[^;]*\}}|{IDENT})", line):
                tok = m.group(1)
                names = group_heads(tok[1:-1]) if tok.startswith("{") else [tok]
                refs += [(nm, lineno) for nm in names if nm and nm != "self"]
    return refs


def crate_modules(src):
    """Top-level modules of a crate: name -> list of files."""
    mods = {}
    for entry in sorted(os.listdir(src)):
        path = os.path.join(src, entry)
        if entry.endswith(".rs") and entry not in ("lib.rs", "main.rs"):
            mods.setdefault(entry[:-3], []).append((path, True))
        elif os.path.isdir(path) and entry != "bin":
            for root, _, files in os.walk(path):
                for f in files:
                    if f.endswith(".rs"):
                        full = os.path.join(root, f)
                        top = os.path.dirname(full) == path and f == "mod.rs"
                        mods.setdefault(entry, []).append((full, top))
    return mods


def cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    failed = False
    checked = 0
    for dirpath, dirnames, _ in os.walk(root):
        dirnames[:] = [d for d in dirnames if d not in ("target", ".git", ".venv", "node_modules", "vendor")]
        src = os.path.join(dirpath, "src")
        if not os.path.isfile(os.path.join(dirpath, "Cargo.toml")) or not os.path.isdir(src):
            continue
        mods = crate_modules(src)
        graph, why = {m: set() for m in mods}, {}
        for m, files in mods.items():
            for path, top in files:
                with open(path, encoding="utf-8") as f:
                    text = strip_comments_and_strings(f.read())
                for dep, line in references(text, top):
                    if dep in mods and dep != m:
                        graph[m].add(dep)
                        why.setdefault((m, dep), f"{os.path.relpath(path, root)}:{line}")
        checked += 1
        for comp in cycles(graph):
            failed = True
            crate = os.path.relpath(dirpath, root)
            print(f"{crate}: modules in a cycle: {', '.join(comp)}")
            for a in comp:
                for b in sorted(graph[a] & set(comp)):
                    print(f"  {a} -> {b}  ({why[(a, b)]})")
    print(f"module cycles: {'found' if failed else 'none'} ({checked} crates checked)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
