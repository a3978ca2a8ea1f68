#!/usr/bin/env python3
"""Fail when modules of a crate import each other in a circle.

For every crate of the workspace, each source file is a module; an edge A -> B is a `use crate::B...`,
`use super::...` (resolved to the parent module) or a path `crate::B::...` in A's code. A module's own
`pub use` of its children are edges too (a parent that re-exports a child depends on it). A file's
`#[cfg(test)] mod tests` is left out. Any cycle is printed and the exit status is 1. Standard library only.
"""

import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
CRATES = [p.parent for p in ROOT.glob("*/Cargo.toml") if (p.parent / "src").is_dir()]


def module_of(src: pathlib.Path, path: pathlib.Path) -> tuple:
    rel = path.relative_to(src).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] in ("mod", "lib", "main"):
        parts = parts[:-1]
    return tuple(parts)


def strip_comments(text: str) -> str:
    """The module's code without comments and without its unit-test module (tests may use anything)."""
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    test = re.search(r"#\[cfg\(test\)\]\s*mod\s+tests\b", text)
    return text[: test.start()] if test else text


def edges_of(module: tuple, text: str, modules: set) -> set:
    out = set()

    def add(target: tuple):
        # the longest known module prefix of the path
        for n in range(len(target), 0, -1):
            if target[:n] in modules and target[:n] != module:
                # a child module's path through its parent is not an edge to the parent
                if module[: n] == target[:n]:
                    return
                out.add(target[:n])
                return

    for m in re.finditer(r"\bcrate::((?:\w+::)*\w+)", text):
        add(tuple(m.group(1).split("::")))
    for m in re.finditer(r"\bsuper::((?:\w+::)*\w+)", text):
        add(module[:-1] + tuple(m.group(1).split("::")))
    # `use super::{a, b}` names items of the parent
    for m in re.finditer(r"\bsuper::\{", text):
        if module[:-1] in modules and module[:-1] != module:
            out.add(module[:-1])
    # a parent's `pub use child::...` (and `use child::...`)
    for m in re.finditer(r"\buse\s+(\w+)::", text):
        child = module + (m.group(1),)
        if child in modules:
            out.add(child)
    return out


def cycles(graph: dict) -> list:
    found, state, stack = [], {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                found.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    return found


def main() -> int:
    bad = 0
    for crate in sorted(CRATES):
        src = crate / "src"
        files = [p for p in src.rglob("*.rs") if "bin" not in p.relative_to(src).parts]
        modules = {module_of(src, p) for p in files}
        graph = {}
        for p in files:
            mod = module_of(src, p)
            graph[mod] = edges_of(mod, strip_comments(p.read_text(encoding="utf-8")), modules)
        for cycle in cycles(graph):
            bad += 1
            names = " -> ".join("::".join(m) or "(root)" for m in cycle)
            print(f"{crate.name}: import circle {names}")
    if bad:
        return 1
    print(f"no import circles in {len(CRATES)} crates")
    return 0


if __name__ == "__main__":
    sys.exit(main())
