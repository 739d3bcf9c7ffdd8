"""How well a ``mrdamper evaluate`` run reproduces another: per policy, the rows that are equal to the bit and the
largest relative difference of the RMSE, with the row where it is.

The same code on another machine of the same kind can round differently (NumPy picks SIMD kernels per CPU:
``numpy.show_runtime()``), and a closed loop can amplify a rounding difference: compare the README's main job run
here with the committed one::

    mrdamper evaluate --out results/evaluate
    python benchmarks/reproduce.py docs/results/evaluate.json results/evaluate/results.json \\
        --json docs/results/reproduce.json
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mr_env.results import simd, write_json


def _rows(data: dict[str, Any], what: str) -> dict[tuple[str, str], float]:
    try:
        return {(r["scenario"], r["policy"]): float(r["rmse"]) for r in data["results"]}
    except (KeyError, TypeError) as exc:
        raise ValueError(
            f"{what} is not a mrdamper evaluate results.json (rows with scenario, policy, rmse): {exc}"
        ) from None


def compare(reference: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    """Per policy of ``reference`` (a results.json's content): rows compared, rows equal to the bit, the largest
    relative RMSE difference and its scenario; and the rows of either that the other lacks."""
    a, b = _rows(reference, "the reference"), _rows(other, "the other run")
    policies: dict[str, dict[str, Any]] = {}
    for (scenario, policy), value in a.items():
        if (scenario, policy) not in b:
            continue
        p = policies.setdefault(policy, {"rows": 0, "identical": 0, "max_relative": 0.0, "at": None})
        new = b[(scenario, policy)]
        p["rows"] += 1
        p["identical"] += int(new == value)
        rel = abs(new - value) / abs(value) if value else (0.0 if new == value else float("inf"))
        if rel > p["max_relative"]:
            p.update(max_relative=rel, at=scenario, reference_rmse=value, other_rmse=new)
    return {
        "policies": policies,
        "rows": sum(p["rows"] for p in policies.values()),
        "identical": sum(p["identical"] for p in policies.values()),
        "only_in_reference": sorted(f"{s} {p}" for s, p in set(a) - set(b)),
        "only_in_other": sorted(f"{s} {p}" for s, p in set(b) - set(a)),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("reference", type=Path, help="the results.json to reproduce (e.g. docs/results/evaluate.json)")
    parser.add_argument("other", type=Path, help="a results.json of the same scenarios and policies")
    parser.add_argument("--json", type=Path, help="write the comparison (and this machine's SIMD set) here")
    args = parser.parse_args(argv)
    try:
        data = [json.loads(p.read_text()) for p in (args.reference, args.other)]
        out = compare(*data)
    except (OSError, ValueError) as exc:
        raise SystemExit(f"reproduce: {exc}") from None
    out["reference"] = {"file": str(args.reference), "measured": data[0].get("provenance", {})}
    out["other"] = {
        "file": str(args.other),
        "measured": data[1].get("provenance", {}),
        "simd": {"numpy": [np.__version__], **simd()},
    }
    print(f"{out['identical']} of {out['rows']} rows equal to the bit")
    print(f"{'policy':<18} {'rows':>4} {'equal':>5} {'max rel. diff':>13}  where")
    for name, p in out["policies"].items():
        print(f"{name:<18} {p['rows']:>4} {p['identical']:>5} {p['max_relative']:>13.2g}  {p['at'] or '–'}")
    if args.json:
        write_json(args.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
