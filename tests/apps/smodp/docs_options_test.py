#!/usr/bin/env python3
"""Every option the documentation gives a command is one its --help lists.

Reads README.md and docs/*.md, finds each `smodp <command> ... --option` (continuation lines
joined), and checks the option against `smodp <command> --help` (`smodp eval --via-dds --help`
for the lines that run eval through a node). Usage: docs_options_test.py SMODP SOURCE_DIR
"""
import glob
import re
import subprocess
import sys


def help_text(smodp, argv):
    r = subprocess.run([smodp] + argv + ["--help"], capture_output=True, text=True, timeout=60)
    return r.stdout + r.stderr


def main():
    smodp, root = sys.argv[1], sys.argv[2]
    top = help_text(smodp, [])
    commands = set(re.findall(r"^\s+([a-z]+)\s", top, re.M))
    helps, missing, checked = {}, [], 0
    for path in sorted(glob.glob(root + "/docs/*.md")) + [root + "/README.md"]:
        text = open(path, encoding="utf-8").read().replace("\\\n", " ")
        for line in text.splitlines():
            for m in re.finditer(r"\bsmodp ((?:sim )?[a-z]+)\b([^`|\n]*)", line):
                command, rest = m.group(1), m.group(2)
                if command.split()[0] not in commands:
                    continue
                argv = command.split() + (["--via-dds"] if "--via-dds" in rest else [])
                key = " ".join(argv)
                if key not in helps:
                    helps[key] = help_text(smodp, argv)
                for option in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", rest):
                    checked += 1
                    if option not in helps[key]:
                        missing.append(f"{path[len(root) + 1:]}: smodp {key} {option}")
    for m in sorted(set(missing)):
        print("not in --help:", m)
    print(f"{checked} documented options checked against {len(helps)} --help texts")
    return 1 if missing or checked == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
