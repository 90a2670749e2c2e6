#!/usr/bin/env python3
"""Import circles between the source files of a Rust crate.

Usage: check_import_cycles.py SRC_DIR [SRC_DIR ...]   (e.g. core/src server/src client/src)
       check_import_cycles.py --self-test            (the checker on small crates it writes)

Builds the graph "file A uses an item defined in file B" from the `use` declarations and the
inline `crate::…` / `super::…` / `self::…` paths of every file, resolving a path through the
`pub use` re-exports of module files to the file that defines the item. A module's own
declarations of its children (`mod x;`, `pub use x::Y;`) are structure, not imports, and are
not edges. Prints each strongly connected component of more than one file and exits 1 when
there is one; prints "no import circles" and exits 0 otherwise.
"""

import os
import re
import sys


def module_files(src):
    """Map module path (tuple) -> file, for the crate rooted at src (lib.rs or main.rs)."""
    files = {}
    for root, _, names in os.walk(src):
        for n in names:
            if not n.endswith(".rs"):
                continue
            p = os.path.join(root, n)
            rel = os.path.relpath(p, src)[:-3].split(os.sep)
            if rel in (["lib"], ["main"]):
                path = ()
            elif rel[-1] == "mod":
                path = tuple(rel[:-1])
            else:
                path = tuple(rel)
            files[path] = p
    return files


def strip_comments(s):
    """The source without comments, string and char literals (a small scanner)."""
    out, i, n = [], 0, len(s)
    char_lit = re.compile(r"'(?:\\.|[^\\'\n]|\\u\{[0-9a-fA-F]+\})'")
    while i < n:
        c = s[i]
        if s.startswith("//", i):
            j = s.find("\n", i)
            i = n if j < 0 else j
        elif s.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if s.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif s.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    i += 1
        elif c == "r" and re.match(r'r#*"', s[i:]) and (i == 0 or not (s[i - 1].isalnum() or s[i - 1] == "_")):
            hashes = re.match(r'r(#*)"', s[i:]).group(1)
            end = s.find('"' + hashes, i + len(hashes) + 2)
            out.append('""')
            i = n if end < 0 else end + 1 + len(hashes)
        elif c == '"':
            i += 1
            while i < n and s[i] != '"':
                i += 2 if s[i] == "\\" else 1
            out.append('""')
            i += 1
        elif c == "'" and char_lit.match(s, i):
            out.append("' '")
            i = char_lit.match(s, i).end()
        else:
            out.append(c)
            i += 1
    return "".join(out)


def use_trees(s):
    """Yield every full path of every `use` declaration (braces expanded)."""
    for m in re.finditer(r"\buse\s+([^;]+);", s):
        yield from expand(m.group(1).replace("\n", " ").replace(" ", ""))


def expand(tree):
    i = tree.find("{")
    if i < 0:
        yield tree.split(" as ")[0]
        return
    prefix, body = tree[:i], tree[i + 1 : tree.rfind("}")]
    depth, start = 0, 0
    parts = []
    for j, ch in enumerate(body):
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(body[start:j])
            start = j + 1
    parts.append(body[start:])
    for p in parts:
        if p:
            yield from expand(prefix + p)


def reexports(files):
    """module path -> {name: module path of the file that defines it} from `pub use` lines."""
    out = {}
    for mod, p in files.items():
        s = strip_comments(open(p).read())
        table = {}
        for m in re.finditer(r"\bpub(?:\([a-z]+\))?\s+use\s+([^;]+);", s):
            for path in expand(m.group(1).replace("\n", " ").replace(" ", "")):
                segs = path.split("::")
                name = segs[-1].split("as")[-1]
                table[name] = segs[:-1]
        out[mod] = table
    return out


def absolute(mod, segs):
    """Resolve a relative path of module `mod` to absolute segments, or None if external."""
    if not segs:
        return None
    if segs[0] == "crate":
        return list(segs[1:])
    if segs[0] in ("super", "self"):
        base = list(mod)
        while segs and segs[0] in ("super", "self"):
            if segs[0] == "super":
                base = base[:-1]
            segs = segs[1:]
        return base + list(segs)
    return None


def resolve(files, rex, segs, depth=0):
    """The module (file) that defines the item named by absolute path segs."""
    # longest prefix that is a module file
    k = len(segs)
    while k > 0 and tuple(segs[:k]) not in files:
        k -= 1
    mod = tuple(segs[:k])
    rest = segs[k:]
    if rest and depth < 8:
        name = rest[0]
        target = rex.get(mod, {}).get(name)
        if target is not None:
            t = absolute(mod, target) if target and target[0] in ("crate", "super", "self") else (
                list(mod) + target if target and tuple(list(mod) + target[:1]) in files else None
            )
            if t is not None:
                return resolve(files, rex, t + [name], depth + 1)
    return mod


def graph(src):
    files = module_files(src)
    rex = reexports(files)
    edges = {m: set() for m in files}
    for mod, p in files.items():
        s = strip_comments(open(p).read())
        paths = list(use_trees(s))
        paths += re.findall(r"\b((?:crate|super|self)(?:::[A-Za-z_][A-Za-z0-9_]*)+)", s)
        for path in paths:
            segs = [x for x in path.split("::") if x and x != "*"]
            a = absolute(mod, segs)
            if a is None:
                continue
            target = resolve(files, rex, a)
            if target == mod or target[: len(mod)] == mod:
                continue  # self, or a module's own children (structure)
            edges[mod].add(target)
    return files, edges


def sccs(edges):
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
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
            out.append(comp)

    sys.setrecursionlimit(10000)
    for v in list(edges):
        if v not in index:
            visit(v)
    return out


def self_test():
    """The checker on made-up crates: circles it must find and structure it must not flag."""
    import tempfile

    cases = {
        # a uses b through a `use`, b uses a through an inline path: a circle
        "circle": ({"lib.rs": "mod a; mod b;", "a.rs": "use crate::b::B; pub struct A;",
                    "b.rs": "pub struct B; fn f() -> crate::a::A { crate::a::A }"}, True),
        # resolved through a parent's re-export: m/x uses m::Y (defined in m/y), m/y uses m/x
        "reexport": ({"lib.rs": "mod m;", "m/mod.rs": "mod x; mod y; pub use y::Y; pub use x::X;",
                      "m/x.rs": "use super::Y; pub struct X;",
                      "m/y.rs": "use super::X; pub struct Y;"}, True),
        # a parent declaring and re-exporting its children, a child using a sibling: no circle
        "tree": ({"lib.rs": "pub mod m; pub use m::X;", "m/mod.rs": "mod x; mod y; pub use x::X;",
                  "m/x.rs": "use super::y::helper; pub struct X;", "m/y.rs": "pub fn helper() {}"},
                 False),
        # a path inside a comment or a string is not an import
        "comments": ({"lib.rs": "mod a; mod b;", "a.rs": "use crate::b::B; pub struct A;",
                      "b.rs": "// crate::a::A\nconst S: &str = \"crate::a::A\"; pub struct B;"},
                     False),
    }
    failed = 0
    for name, (files, circle) in cases.items():
        with tempfile.TemporaryDirectory() as d:
            for rel, text in files.items():
                path = os.path.join(d, rel)
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "w") as f:
                    f.write(text)
            _, edges = graph(d)
            found = any(len(c) > 1 for c in sccs(edges))
            if found != circle:
                failed += 1
                print(f"self-test {name}: expected circle={circle}, found {found}")
    print(f"self-test: {len(cases) - failed} passed, {failed} failed")
    return 1 if failed else 0


def main():
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    bad = 0
    for src in sys.argv[1:]:
        files, edges = graph(src)
        for comp in sccs(edges):
            if len(comp) > 1:
                bad += 1
                names = sorted(os.path.relpath(files[m]) for m in comp)
                print(f"import circle in {src}: " + " <-> ".join(names))
                for m in sorted(comp):
                    for t in sorted(edges[m] & set(comp)):
                        print(f"    {os.path.relpath(files[m])} uses {os.path.relpath(files[t])}")
    if bad:
        return 1
    print("no import circles in " + ", ".join(sys.argv[1:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
