#!/usr/bin/env python3
"""What states.mcap costs: the paper's heliogyro (sdirk2, n = 20, d = 1e-3,
full deployment, --jobs 1) with and without the recording, interleaved in
pairs so that a noisy machine drifts both alike; the medians of wall and
CPU time (user + system of the process) and the recording's share.

    python3 benches/recording.py [PAIRS] [--set KEY=VALUE ...]

Builds the release binary first; the outputs go to a temporary directory
(on the disk of $TMPDIR: set TMPDIR=/dev/shm to leave the disk out)."""

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "unspool"
args = sys.argv[1:]
pairs = int(args.pop(0)) if args and args[0].isdigit() else 15
subprocess.run(["cargo", "build", "--release", "--locked", "--quiet"], cwd=ROOT, check=True)
base = [str(BIN), "run", str(ROOT / "scenarios" / "paper-heliogyro.toml"), "--set", "integrator.method=sdirk2",
        "--set", "sweep.thread.nodes=[20]", "--set", "sweep.thread.damping=[1e-3]", "-q", "--force", "--jobs", "1", *args]
times = {False: [], True: []}
with tempfile.TemporaryDirectory() as out:
    for _ in range(pairs):
        for mcap in (False, True):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            command = base + ["--out", f"{out}/{mcap}", "--set", f"output.mcap={str(mcap).lower()}"]
            subprocess.run(command, check=True)
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
            times[mcap].append((wall, cpu))
    size = next(Path(out, "True", "runs").glob("*/states.mcap")).stat().st_size
median = {k: [statistics.median(x[i] for x in v) for i in (0, 1)] for k, v in times.items()}
for mcap in (False, True):
    print(f"output.mcap = {str(mcap).lower():5}: wall {1e3 * median[mcap][0]:7.1f} ms, CPU {1e3 * median[mcap][1]:7.1f} ms (medians of {pairs})")
(w0, c0), (w1, c1) = median[False], median[True]
print(f"recording: {1e3 * (w1 - w0):.1f} ms of wall ({100 * (w1 - w0) / w1:.1f} % of the run), "
      f"{1e3 * (c1 - c0):.1f} ms of CPU ({100 * (c1 - c0) / c1:.1f} %); states.mcap {size / 1e6:.2f} MB")
