#!/usr/bin/env python3
"""The module layers of crates/bevy_ffd/src: reads every module's `crate::` paths (in `use`
lines and inline), resolves names re-exported by lib.rs to the module that defines them,
and checks them against the layers below. A module may import from its own layer or a
lower one; an import from a higher layer, or an import cycle between top-level modules
(a folder counts as one), fails.

    python3 scripts/module_layers.py           # the check (exit 1 on a violation)
    python3 scripts/module_layers.py --graph   # every arrow, for reading

The layers are stated in the crate docs (lib.rs, "How the crate is built"); this file is
their one owner, and a new module must be given a layer here.
"""

import os
import re
import sys

SRC = os.path.join(os.path.dirname(__file__), "..", "crates", "bevy_ffd", "src")

# Layer of each top-level module (a folder counts as one module), lowest first.
LAYERS = [
    # 0 base: sets, problems and the error enums they name, settings, the clock
    ("base", ["schedule", "problem", "settings", "clock", "text_asset"]),
    # 1 user components: data and pure functions
    ("components", ["lattice", "target", "layer", "mask", "options"]),
    # 2 per-entity state handed between systems: the lattice's shape, the mesh's
    # placement and spaces, the mesh's state, the control-point entities of a lattice
    ("state", ["shape", "space", "protocol", "control_point"]),
    # 3 evaluation: mesh reads and writes, a stack's evaluation
    ("evaluation", ["mesh_io", "stack"]),
    # 4 systems: lattice side, mesh side, attachments
    ("systems", ["track", "sync", "layout", "spring", "soft", "volume", "manipulate", "pose",
                 "masks", "deform", "skinning", "socket"]),
    # 5 backends and importers
    ("backends", ["gpu", "blender", "gizmo", "physics"]),
    # 6 assembly
    ("assembly", ["plugin", "testing", "lib"]),
]


def layer_of(module):
    for i, (_, modules) in enumerate(LAYERS):
        if module in modules:
            return i
    return None


def top(path):
    rel = os.path.relpath(path, SRC)
    first = rel.split(os.sep)[0]
    return first[:-3] if first.endswith(".rs") else first


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line.split("//")[0] for line in text.splitlines())


def reexports(lib):
    """Names lib.rs re-exports: name -> the top-level module they come from."""
    out = {}
    for m in re.finditer(r"pub use (\w+)::(\{[^}]*\}|\w+);", strip_comments(lib)):
        module, names = m.group(1), m.group(2)
        if module == "crate":
            continue  # the prelude
        for name in re.findall(r"\w+", names):
            out[name] = module
    return out


def targets(text, names, modules):
    """The top-level modules a file's `crate::` paths reach."""
    found = set()
    text = strip_comments(text)
    # `use crate::{a::B, C, d::{E, F}}` and `crate::x::y` alike: take each path's first
    # segment after `crate::`, or, in braces, each item's first segment.
    for m in re.finditer(r"crate::(\{(?:[^{}]|\{[^{}]*\})*\}|\w+)", text):
        head = m.group(1)
        items = re.findall(r"(?:^|[{,])\s*(\w+)", head) if head.startswith("{") else [head]
        for item in items:
            if item in modules:
                found.add(item)
            elif item in names:
                found.add(names[item])
    return found


def graph():
    files = []
    for root, _, fs in os.walk(SRC):
        files += [os.path.join(root, f) for f in fs if f.endswith(".rs")]
    modules = {top(f) for f in files}
    lib = open(os.path.join(SRC, "lib.rs")).read()
    names = reexports(lib)
    arrows = {}  # (from, to) -> files
    for f in files:
        src = top(f)
        if src == "lib":
            continue
        for dst in targets(open(f).read(), names, modules):
            if dst != src and dst not in ("prelude",):
                arrows.setdefault((src, dst), []).append(os.path.relpath(f, SRC))
    return modules, arrows


def cycles(arrows):
    """Strongly connected components of more than one module (Tarjan)."""
    nodes = sorted({a for a, _ in arrows} | {b for _, b in arrows})
    succ = {n: sorted(b for a, b in arrows if a == n) for n in nodes}
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in succ[v]:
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

    for n in nodes:
        if n not in index:
            visit(n)
    return out


def main():
    modules, arrows = graph()
    bad = []
    unplaced = sorted(m for m in modules if layer_of(m) is None)
    for m in unplaced:
        bad.append(f"module `{m}` has no layer (give it one in scripts/module_layers.py)")
    upward = []
    for (a, b), files in sorted(arrows.items()):
        la, lb = layer_of(a), layer_of(b)
        if la is not None and lb is not None and lb > la:
            upward.append((a, b, files))
    for a, b, files in upward:
        bad.append(
            f"`{a}` ({LAYERS[layer_of(a)][0]}) imports `{b}` ({LAYERS[layer_of(b)][0]}), "
            f"a higher layer, in {', '.join(sorted(set(files)))}"
        )
    for comp in cycles(arrows):
        bad.append("import cycle: " + " ↔ ".join(comp))
    if "--graph" in sys.argv:
        for (a, b), files in sorted(arrows.items()):
            print(f"{a} -> {b}  ({', '.join(sorted(set(files)))})")
        print(f"{len(modules)} modules, {len(arrows)} arrows")
    if bad:
        print("\n".join(bad))
        print(f"module layers: {len(bad)} violation(s)")
        return 1
    print(f"module layers: {len(modules)} modules on {len(LAYERS)} layers, "
          f"{len(arrows)} arrows, none upward, no cycle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
