#!/usr/bin/env python3
"""Lines per function of the workspace's Rust code, tests excluded: the figure issue 12 asks for.

  fn_lengths.py [--top N] [--json] [ROOT]     ROOT defaults to the repository this script is in

A function's length is its lines from the line of `fn` to the line of its closing brace, both
included (attributes and doc comments above it are not counted; a nested `fn` counts in its own
right and inside its parent). Excluded as tests: the `tests/` crate and every crate's `tests/`
folder, modules declared under `#[cfg(test)]` (inline `mod x { ... }` or a file `mod x;`), and
functions marked `#[test]`. `target/` and hidden folders are skipped.

The scanner knows Rust's comments (nested block comments too), strings, raw strings, byte strings,
char literals and lifetimes, so braces inside them do not count; it does not expand macros.
"""

import argparse
import json
import pathlib
import re
import sys

CHAR_LITERAL = re.compile(r"'(?:\\(?:x[0-9a-fA-F]{2}|u\{[0-9a-fA-F_]{1,8}\}|.)|[^\\'\n])'")
RAW_STRING = re.compile(r'b?r(#*)"')
IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def tokens(text):
    """(kind, value, line) for identifiers, punctuation and attributes; literals and comments dropped."""
    i, line, n = 0, 1, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            i += 1
        elif c.isspace():
            i += 1
        elif text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if text.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif text.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    line += text[i] == "\n"
                    i += 1
        elif (m := RAW_STRING.match(text, i)) and (i == 0 or not text[i - 1].isalnum()):
            end = '"' + m.group(1)
            j = text.find(end, m.end())
            j = n if j < 0 else j + len(end)
            line += text.count("\n", i, j)
            i = j
        elif c == '"' or (c == "b" and text.startswith('b"', i)):
            i += 1 if c == '"' else 2
            while i < n and text[i] != '"':
                if text[i] == "\\":
                    line += text[i + 1] == "\n"
                    i += 2
                    continue
                line += text[i] == "\n"
                i += 1
            i += 1
        elif c == "'" or (c == "b" and text.startswith("b'", i)):
            start = i + (c == "b")
            m = CHAR_LITERAL.match(text, start)
            # A lifetime or label ('a, 'outer:) is not a literal: skip the quote alone.
            i = m.end() if m else start + 1
        elif c == "#" and text.startswith("[", i + 1) or text.startswith("#![", i):
            # An attribute, kept whole (brackets balanced) so `#[cfg(test)]` can be recognised.
            j = text.index("[", i)
            depth, k = 0, j
            while k < n:
                depth += (text[k] == "[") - (text[k] == "]")
                if depth == 0:
                    break
                k += 1
            yield ("attr", re.sub(r"\s+", "", text[j + 1 : k]), line)
            line += text.count("\n", i, k + 1)
            i = k + 1
        elif m := IDENT.match(text, i):
            yield ("ident", m.group(0), line)
            i = m.end()
        else:
            yield ("punct", c, line)
            i += 1


def scan(path):
    """Functions of one file: (name, first line, last line, is_test), and the files `#[cfg(test)] mod x;` names."""
    toks = list(tokens(path.read_text(encoding="utf-8")))
    functions, test_files = [], []
    # Stack of open braces: for each, (kind, name, test) with kind "fn", "test-mod", "impl" or "".
    stack = []
    pending_attrs = []
    pending = None  # ("fn", name, line, test) or ("mod", name, test) or ("impl", name), until its brace
    i, sig_depth = 0, 0
    in_test = lambda: any(s[2] for s in stack)  # noqa: E731
    while i < len(toks):
        kind, val, line = toks[i]
        if kind == "attr":
            pending_attrs.append(val)
            i += 1
            continue
        if kind == "ident" and val == "fn" and i + 1 < len(toks) and toks[i + 1][0] == "ident":
            is_test = "test" in pending_attrs or any(a.startswith("cfg(test") for a in pending_attrs)
            pending = ("fn", toks[i + 1][1], line, is_test)
            sig_depth = 0  # ( and [ open in the signature: `[f64; 3]` holds a `;`
            pending_attrs = []
            i += 2
            continue
        if kind == "ident" and val == "mod" and i + 1 < len(toks) and toks[i + 1][0] == "ident":
            is_test = "cfg(test)" in pending_attrs
            name = toks[i + 1][1]
            if i + 2 < len(toks) and toks[i + 2][1] == ";":
                if is_test or in_test():
                    paths = [a[len('path="') : -1] for a in pending_attrs if a.startswith('path="')]
                    test_files.append(paths[0] if paths else name)
            else:
                pending = ("mod", name, is_test)
            pending_attrs = []
            i += 2
            continue
        if kind == "ident" and val in ("impl", "trait") and pending is None:
            # The type name: the last identifier before the brace (skipping generics' contents).
            j, depth, name = i + 1, 0, "?"
            while j < len(toks) and not (toks[j][1] in "{;" and depth == 0):
                depth += (toks[j][1] == "<") - (toks[j][1] == ">")
                if toks[j][0] == "ident" and depth == 0 and toks[j][1] not in ("for", "where", "dyn"):
                    name = toks[j][1]
                if toks[j][1] == "where":
                    break
                j += 1
            pending = ("impl", name)
        if kind == "punct" and pending and pending[0] == "fn":
            sig_depth += (val in "([") - (val in ")]")
            if val == ";" and sig_depth == 0:
                pending = None  # a declaration without a body (trait method, extern)
        if kind == "punct" and val == "{":
            if pending and pending[0] == "fn":
                owner = next((s[1] for s in reversed(stack) if s[0] == "impl"), None)
                name = f"{owner}::{pending[1]}" if owner else pending[1]
                stack.append(("fn", (name, pending[2]), pending[3] or in_test()))
            elif pending and pending[0] == "mod":
                stack.append(("mod", pending[1], pending[2] or in_test()))
            elif pending and pending[0] == "impl":
                stack.append(("impl", pending[1], in_test()))
            else:
                stack.append(("", None, in_test()))
            pending = None
        elif kind == "punct" and val == "}" and stack:
            k, what, test = stack.pop()
            if k == "fn":
                functions.append((what[0], what[1], line, test))
        if kind != "attr":
            pending_attrs = [] if kind == "punct" and val in ";{}" else pending_attrs
        i += 1
    return functions, test_files


def rust_files(root):
    for p in sorted(root.rglob("*.rs")):
        rel = p.relative_to(root)
        parts = rel.parts
        if parts[0] == "target" or any(x.startswith(".") for x in parts) or "tests" in parts[:-1]:
            continue
        yield p


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", nargs="?", default=pathlib.Path(__file__).resolve().parent.parent)
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    root = pathlib.Path(a.root)
    files = list(rust_files(root))
    scanned = {p: scan(p) for p in files}
    excluded = set()
    for p, (_, test_mods) in scanned.items():
        # `mod x;` in a/b.rs or a/b/mod.rs (or lib.rs/main.rs) lives in a/b/x.rs, a/b/x/mod.rs or
        # beside it; a #[path] is relative to the declaring file's folder.
        base = p.parent if p.name in ("mod.rs", "lib.rs", "main.rs") else p.parent / p.stem
        for m in test_mods:
            if m.endswith(".rs"):
                excluded.add((p.parent / m).resolve())
            else:
                excluded |= {(base / f"{m}.rs").resolve(), (base / m / "mod.rs").resolve()}
    rows = []
    for p, (fns, _) in scanned.items():
        if p.resolve() in excluded:
            continue
        for name, first, last, test in fns:
            if not test:
                rows.append((last - first + 1, str(p.relative_to(root)), first, name))
    rows.sort(key=lambda r: (-r[0], r[1], r[2]))
    top = rows[: a.top]
    if a.json:
        out = {
            "functions": len(rows),
            "files": len(files) - len(excluded & {f.resolve() for f in files}),
            "top": [{"lines": n, "file": f, "line": ln, "function": fn} for n, f, ln, fn in top],
        }
        json.dump(out, sys.stdout, indent=2)
        print()
        return
    print(f"{len(rows)} functions outside tests; the {len(top)} longest (lines, fn line to closing brace):")
    for n, f, ln, fn in top:
        print(f"{n:5}  {fn}  ({f}:{ln})")


if __name__ == "__main__":
    main()
