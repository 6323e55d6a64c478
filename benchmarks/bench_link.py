"""Timing of the rig link in real time: the commands a user runs, as two processes,

    rdip virtual-rig --port PORT --link F &          (real time: no --lockstep)
    rdip hil --port "$(cat F)" --out DIR

repeated --repeats times over each --port kind; from each run's DIR/link_timing.json and the
rig's statistics it prints whether the 65 s tour was flown, the host's loop latency (a SAMPLE
decoded -> its COMMAND written; median, 99.9th percentile, max), the host's deadline misses
(latency > 1 ms), the commands the rig missed (not there by its next tick), samples the host
skipped (a newer one was already queued), the rig's own tick lateness, and the machine's load.
The baseline is the lockstep run of the same tour in the same script (no deadlines: its
latency is the host's pure computation per sample).

    python benchmarks/bench_link.py --repeats 3 --ports udp pty
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RDIP = str(Path(sys.executable).with_name("rdip"))


def one_run(port: str, lockstep: bool, root: Path, cache: str | None) -> dict:
    link, stats, out = root / "rig.link", root / "rig.json", root / "hil"
    for p in (link, stats):
        p.unlink(missing_ok=True)
    address = "pty" if port == "pty" else "udp://127.0.0.1:0"
    rig_cmd = [RDIP, "virtual-rig", "--port", address, "--link", str(link), "--stats", str(stats)]
    rig = subprocess.Popen(
        rig_cmd + (["--lockstep"] if lockstep else []),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    while not (link.exists() and link.read_text().strip()):
        if rig.poll() is not None:
            raise SystemExit(f"the virtual rig exited: {rig.stderr.read()}")
        time.sleep(0.05)
    load0 = os.getloadavg()[0]
    hil = [RDIP, "hil", "--port", link.read_text().strip(), "--out", str(out), "--force"]
    hil += ["--cache", cache] if cache else []
    host = subprocess.run(hil, capture_output=True, text=True)
    rig.wait(timeout=60)
    doc = json.loads((out / "link_timing.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    rig_stats = json.loads(stats.read_text()) if stats.exists() else {}
    ticks = rig_stats.get("ticks") or {}
    return {
        "port": port,
        "lockstep": lockstep,
        "flown": doc["stop"] is None and host.returncode == 0,
        "succeeded": sum(t["success"] for t in summary["transitions"]),
        "stop": None if doc["stop"] is None else doc["stop"]["reason"],
        "samples": doc["samples"],
        "lat_median": doc["latency_us"]["median"],
        "lat_p99_9": doc["latency_us"]["p99_9"],
        "lat_max": doc["latency_us"]["max"],
        "host_misses": doc["host_deadline_misses"],
        "rig_missed": doc["rig_missed_commands"],
        "skipped": doc.get("samples_skipped", 0),
        "rig_late_p99": ticks.get("late_p99_us"),
        "rig_overruns": rig_stats.get("overruns"),
        "conditions": doc.get("host_conditions", ""),
        "load": round((load0 + os.getloadavg()[0]) / 2, 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ports", nargs="+", default=["udp", "pty"], choices=["udp", "pty"])
    ap.add_argument("--cache", default=None, help="trajectory cache (default: rdip's)")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rows.append(one_run(args.ports[0], True, root, args.cache))  # baseline, warms the cache
        for port in args.ports:
            for _ in range(args.repeats):
                rows.append(one_run(port, False, root, args.cache))
    head = (
        "port  mode      flown  ok  samples  lat med  lat p99.9  lat max  host miss  rig missed"
        "  skipped  rig late p99  load"
    )
    print(head)
    for r in rows:
        print(
            f"{r['port']:<5} {'lockstep' if r['lockstep'] else 'realtime':<9} "
            f"{'yes' if r['flown'] else 'NO':<6} {r['succeeded']:>2}  {r['samples']:>7}  "
            f"{r['lat_median']:>6.0f}  {r['lat_p99_9']:>9.0f}  {r['lat_max']:>7.0f}  "
            f"{r['host_misses']:>9}  {r['rig_missed']:>10}  {r['skipped']:>7}  "
            f"{r['rig_late_p99'] if r['rig_late_p99'] is not None else '-':>12}  {r['load']:>4}"
        )
        if r["stop"]:
            print(f"      stopped: {r['stop']}")
    base = rows[0]["lat_median"]
    for port in args.ports:
        rt = [r for r in rows[1:] if r["port"] == port]
        med = statistics.median(r["lat_median"] for r in rt)
        p999 = statistics.median(r["lat_p99_9"] for r in rt)
        print(
            f"{port}: real time, median over {len(rt)} runs: latency median {med:.0f} us "
            f"({med / base:.2f}x the lockstep baseline's {base:.0f} us), 99.9th percentile "
            f"{p999:.0f} us; {sum(r['flown'] for r in rt)}/{len(rt)} tours flown whole; host "
            f"conditions: {rt[0]['conditions']}"
        )


if __name__ == "__main__":
    main()
