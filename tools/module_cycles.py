#!/usr/bin/env python3
"""Lists the module circles of each crate: module A names `crate::B` (or `super::B` from a
child) while B, directly or through others, names A. docs/architecture.md's one-way rule
says there are none; `.ci/layering` runs this and fails on any.

A module is a file under src/ (`a/b.rs` or `a/b/mod.rs` is `a::b`); references are the
paths `crate::x::y` in its text, comments excluded, resolved to the longest module that
exists. A child's reference to its own parent (`use super::*`, `crate::a` from `a::b`) is
not an edge: a parent owns its children."""
import os
import re
import sys


def modules(src):
    mods = {}
    for root, _, files in os.walk(src):
        for f in files:
            if not f.endswith(".rs"):
                continue
            path = os.path.join(root, f)
            rel = os.path.relpath(path, src)[:-3].split(os.sep)
            if rel[-1] == "mod":
                rel = rel[:-1]
            if rel in (["lib"], ["main"]):
                rel = []
            mods["::".join(rel)] = path
    return mods


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line.split("//")[0] for line in text.splitlines())


def refs(mod, text, names):
    out = set()
    parent = mod.rsplit("::", 1)[0] if "::" in mod else ""
    for m in re.finditer(r"\b(crate|super)((?:::\w+)+)", text):
        base = [] if m.group(1) == "crate" else (parent.split("::") if parent else [])
        parts = base + m.group(2).strip(":").split("::")
        # also `use crate::{a, b::c}` groups
        for k in range(len(parts), 0, -1):
            cand = "::".join(parts[:k])
            if cand in names:
                out.add(cand)
                break
    for m in re.finditer(r"\b(crate|super)::\{([^}]*)\}", text):
        base = [] if m.group(1) == "crate" else (parent.split("::") if parent else [])
        for item in m.group(2).split(","):
            parts = base + item.strip().split("::")
            for k in range(len(parts), 0, -1):
                cand = "::".join(parts[:k])
                if cand in names:
                    out.add(cand)
                    break
    # a module's own ancestors and itself are not edges
    anc = {mod}
    p = mod
    while p:
        p = p.rsplit("::", 1)[0] if "::" in p else ""
        anc.add(p)
    return {r for r in out if r not in anc and not r.startswith(mod + "::")}


def cycles(graph):
    found, index, low, stack, on, n = [], {}, {}, [], set(), [0]

    def strong(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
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
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            strong(v)
    return found


def main(roots):
    bad = 0
    for root in roots:
        src = os.path.join(root, "src")
        if not os.path.isdir(src):
            continue
        mods = modules(src)
        graph = {}
        for mod, path in mods.items():
            with open(path, encoding="utf-8") as f:
                graph[mod] = refs(mod, strip_comments(f.read()), mods)
        for comp in cycles(graph):
            bad += 1
            print(f"module circle in {root}: " + " <-> ".join(c or "(root)" for c in comp))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.setrecursionlimit(10000)
    sys.exit(main(sys.argv[1:]))
