#!/usr/bin/env python3
"""Every ctest test carries exactly one tier label (unit, integration, e2e) and that tier's
timeout, so `ctest -L unit` and the other tiers together run everything (README.md,
"Developing"). Usage: tiers_test.py CTEST BUILD_DIR UNIT_S INTEGRATION_S E2E_S"""

import json
import subprocess
import sys


def main():
    ctest, build = sys.argv[1], sys.argv[2]
    timeouts = dict(zip(("unit", "integration", "e2e"), map(float, sys.argv[3:6])))
    out = subprocess.run([ctest, "--test-dir", build, "--show-only=json-v1"], check=True,
                         capture_output=True, text=True).stdout
    errors = []
    tests = json.loads(out)["tests"]
    for t in tests:
        props = {p["name"]: p["value"] for p in t.get("properties", [])}
        tiers = [x for x in props.get("LABELS", []) if x in timeouts]
        if len(tiers) != 1:
            errors.append(f"{t['name']}: tier labels {tiers}, expected exactly one")
            continue
        if float(props.get("TIMEOUT", 0)) != timeouts[tiers[0]]:
            errors.append(f"{t['name']}: timeout {props.get('TIMEOUT')}, its tier "
                          f"{tiers[0]} has {timeouts[tiers[0]]:g}")
    for e in errors:
        print(e)
    print(f"{len(tests)} tests checked, {len(errors)} problems")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
