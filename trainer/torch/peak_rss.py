#!/usr/bin/python3
"""Runs a command and reports the peak resident memory of every process it starts.

  peak_rss.py [--json FILE] -- COMMAND ...

Polls /proc every 0.2 s for the command's descendants and keeps each one's VmHWM (the
kernel's own high-water mark of its resident set, so a peak between two polls is not
missed, only the last 0.2 s of a process's life). A process's name is its command line
with the interpreter left out. Resident pages shared after a fork (DataLoader workers)
count in each process that maps them, so the per-process figures are upper bounds of what
each adds.
"""

import json
import os
import subprocess
import sys
import time


def children_map():
    kids = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(d))
    return kids


def descendants(pid):
    kids, out, todo = children_map(), [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += kids.get(p, [])
    return out


def hwm_kib(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            parts = f.read().decode(errors="replace").split("\0")
    except OSError:
        return "?"
    parts = [p for p in parts if p]
    return " ".join(parts[1:] if parts and "python" in parts[0] else parts)[:120]


def main():
    argv = sys.argv[1:]
    out_json = None
    if argv[:1] == ["--json"]:
        out_json, argv = argv[1], argv[2:]
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if not argv:
        raise SystemExit(__doc__)
    t0 = time.time()
    proc = subprocess.Popen(argv)
    peaks, names = {}, {}
    while proc.poll() is None:
        for p in descendants(proc.pid):
            h = hwm_kib(p)
            if h is not None:
                peaks[p] = max(peaks.get(p, 0), h)
                names.setdefault(p, cmdline(p))
        time.sleep(0.2)
    rows = sorted(({"pid": p, "peak_rss_mb": round(k / 1024, 1), "cmd": names[p]}
                   for p, k in peaks.items()), key=lambda r: -r["peak_rss_mb"])
    res = {"returncode": proc.returncode, "seconds": round(time.time() - t0, 1),
           "max_peak_rss_mb": rows[0]["peak_rss_mb"] if rows else 0.0, "processes": rows}
    for r in rows:
        print(f"peak_rss: {r['peak_rss_mb']:9.1f} MB  pid {r['pid']}  {r['cmd']}", file=sys.stderr)
    print(f"peak_rss: max {res['max_peak_rss_mb']} MB over {len(rows)} processes, "
          f"{res['seconds']} s, exit {proc.returncode}", file=sys.stderr)
    if out_json:
        with open(out_json, "w") as f:
            json.dump(res, f, indent=1)
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
