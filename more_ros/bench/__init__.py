"""The benchmarks, one module each (``more-ros bench NAME``): sim, gait, vla, convert.

:func:`report` is how every one prints: one JSON object with --json, else aligned lines.
"""
from __future__ import annotations

import json


def report(result: dict, as_json: bool) -> int:
    if as_json:
        print(json.dumps(result))
    else:
        width = max(len(k) for k in result) if result else 0
        for key, value in result.items():
            print(f"{key:>{width}}: {value}")
    return 0
