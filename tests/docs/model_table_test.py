#!/usr/bin/env python3
"""docs/model.md's table of implementations: every symbol it names is defined in the file it
names, so renaming a stage without updating the table fails.

A cell is one or more groups separated by ';', each a backquoted path followed by backquoted
symbols. A C++ symbol `A::f` is defined when a line starting at column 0 (Google style puts
definitions there) holds `A::f(` or `A<...>::f(`; a plain `f` when such a line holds `f(` as a
whole word. A Python symbol `C.m` is defined when `def m(` follows `class C` before the next
top-level class; a plain `f` by `def f(` or `class f`.
Usage: model_table_test.py SOURCE_DIR"""

import os
import re
import sys

SECTION = "## Where each section is computed"


def table_rows(text):
    start = text.index(SECTION)
    rows = []
    for line in text[start:].splitlines()[1:]:
        if line.startswith("## "):
            break
        if line.startswith("|") and not line.startswith("|---") and "runtime |" not in line:
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def cpp_defines(src, sym):
    if "::" in sym:
        cls, name = sym.rsplit("::", 1)
        pat = re.compile(r"^\S.*\b" + re.escape(cls) + r"(<[^>]*>)?::" + re.escape(name) + r"\s*\(",
                         re.M)
    else:
        pat = re.compile(r"^\S.*(?<![\w:.])" + re.escape(sym) + r"\s*\(", re.M)
    return any(not m.group(0).lstrip().startswith("//") for m in pat.finditer(src))


def py_defines(src, sym):
    if "." in sym:
        cls, name = sym.split(".", 1)
        m = re.search(r"^class " + re.escape(cls) + r"\b.*$", src, re.M)
        if not m:
            return False
        body = src[m.end():]
        nxt = re.search(r"^class ", body, re.M)
        body = body[:nxt.start()] if nxt else body
        return re.search(r"^\s+def " + re.escape(name) + r"\(", body, re.M) is not None
    return re.search(r"^(def " + re.escape(sym) + r"\(|class " + re.escape(sym) + r"\b)", src,
                     re.M) is not None


def main():
    root = sys.argv[1]
    doc = open(os.path.join(root, "docs", "model.md"), encoding="utf-8").read()
    rows = table_rows(doc)
    errors, checked = [], 0
    if len(rows) < 12:
        errors.append(f"the table has {len(rows)} rows, expected one per section (12 or more)")
    for row in rows:
        for cell in row[1:]:
            if cell == "—":
                continue
            for group in cell.split(";"):
                names = re.findall(r"`([^`]+)`", group)
                if not names:
                    errors.append(f"§{row[0]}: a cell group without names: '{group.strip()}'")
                    continue
                path, symbols = names[0], names[1:]
                full = os.path.join(root, path)
                if not os.path.isfile(full):
                    errors.append(f"§{row[0]}: {path} does not exist")
                    continue
                if not symbols:
                    errors.append(f"§{row[0]}: {path} names no symbol")
                src = open(full, encoding="utf-8").read()
                defines = py_defines if path.endswith(".py") else cpp_defines
                for sym in symbols:
                    checked += 1
                    if not defines(src, sym):
                        errors.append(f"§{row[0]}: {sym} is not defined in {path}")
    for e in errors:
        print("docs/model.md:", e)
    print(f"{checked} symbols checked, {len(errors)} problems")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
