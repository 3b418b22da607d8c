"""``tacguide report DIR``: recompute every DIR/<scene>/metrics.json from the recordings it names.

    tacguide report out/

For each metrics.json under DIR: the flights' figures and the tactical/baseline comparison are
recomputed from the tlogs (pymavlink), the SITL's status lines and the daemon's logs alone
(service/demo/record.py), and compared with the file. Prints one line per figure that differs
(file, figure, both values) and exits 1 if any does; 2 when there is nothing to check or a
recording is missing; 0 when every figure agrees.
"""

from __future__ import annotations

import json
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "report", help="recompute the demo's metrics.json files from their tlogs and logs",
        description="Recompute every DIR/<scene>/metrics.json from the tlogs and logs it names "
        "and fail, naming the figure, where the file says something else.")
    p.add_argument("dir", metavar="DIR", help="the demo's output directory (e.g. out/)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from service.demo.metrics import MetricsError
    from service.demo.record import differences, recompute
    from service.errors import fail

    root = Path(args.dir)
    files = sorted(root.glob("*/metrics.json")) + ([root / "metrics.json"]
                                                    if (root / "metrics.json").is_file() else [])
    if not files:
        return fail(f"{root}: no */metrics.json to check (run tacguide demo --out {root})")
    bad = 0
    for path in files:
        try:
            stored = json.loads(path.read_text())
            fresh = recompute(stored, path.parent)
        except MetricsError as exc:  # a recording it names is missing or unreadable
            return fail(str(exc))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            what = f"no key {exc}" if isinstance(exc, KeyError) else str(exc)
            return fail(f"{path}: not a demo metrics file ({what})")
        diffs = differences(stored, fresh)
        for d in diffs:
            print(f"{path}: {d}")
        bad += len(diffs)
        if not diffs:
            n = sum(len(f["metrics"]) for f in fresh["flights"].values())
            print(f"{path}: {n} figures of {len(fresh['flights'])} flights agree")
    return 1 if bad else 0
