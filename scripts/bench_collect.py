"""Benchmark: a seeded random-policy collection with 1 and with 2 worker processes.

Both runs record the same transitions from jittered starts on map1–map4, as the full profile's
collection does, and the script checks that their chunks are byte-identical. Worker start-up and
env construction are included, as a collection pays them once; they cost a few seconds, so a short
collection understates what 2 workers buy a long one (248 transitions: 1.43×). The target is 1.8×
on 2 free cores; other load on the machine lowers it, so the load average is printed too.

    python scripts/bench_collect.py                   # 1,000 transitions (about 6.5 min idle)
    python scripts/bench_collect.py -n 248
"""

from __future__ import annotations

import argparse
import hashlib
import os
import tempfile
import time
from pathlib import Path

from sb3_slamirl.data.collect import CollectConfig, collect
from sb3_slamirl.envs import PAPER_MAPS


def timed(workers: int, n_transitions: int, config: CollectConfig, out: Path) -> tuple[float, dict[str, str]]:
    """Seconds to collect ``n_transitions`` into ``out`` with ``workers``, and each chunk's digest."""
    start = time.perf_counter()
    collect(out, n_transitions, config, workers=workers, progress_bar=False)
    seconds = time.perf_counter() - start
    chunks = sorted((out / "chunks").iterdir())
    return seconds, {path.name: hashlib.sha1(path.read_bytes()).hexdigest() for path in chunks}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-n", "--n-transitions", type=int, default=1000, help="transitions per run")
    parser.add_argument("--max-steps", type=int, default=60, help="episode time limit (the full profile's)")
    args = parser.parse_args()

    config = CollectConfig(maps=PAPER_MAPS, max_steps=args.max_steps, start_jitter=(0.3, 10.0))
    with tempfile.TemporaryDirectory(prefix="bench_collect_") as tmp:
        one, chunks_one = timed(1, args.n_transitions, config, Path(tmp) / "one")
        two, chunks_two = timed(2, args.n_transitions, config, Path(tmp) / "two")
    # Two workers may record a few episodes past the last one needed; those are not compared.
    differ = sorted(name for name in chunks_one if chunks_two.get(name) != chunks_one[name])
    if differ:
        raise SystemExit(f"2 workers recorded other chunks than 1 worker: {differ}")
    n = args.n_transitions
    print(f"{n} transitions at 320x240 on {', '.join(PAPER_MAPS)}, {len(chunks_one)} episodes, same chunks")
    print(f"1 worker:  {one:.1f} s ({n / one:.2f} transitions/s)")
    print(f"2 workers: {two:.1f} s ({n / two:.2f} transitions/s)")
    print(f"speed-up {one / two:.2f}x (target 1.8x); load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
