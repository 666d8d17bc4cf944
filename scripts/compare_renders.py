"""Check that two versions of the code render the certified maps alike, pixel for pixel.

Their certification (``slamirl certify``, reused by map fingerprint) measured these renders, so a
change to the world or the maps must leave them byte-identical. Save with each version, then compare
(the editable install maps ``envs/`` into ``sb3_slamirl``, so the other version needs a tree of its own):

    mkdir /tmp/main && git archive main | tar -x -C /tmp/main
    mkdir /tmp/main_pkg && cp -r /tmp/main/sb3_slamirl /tmp/main_pkg/
    cp -r /tmp/main/envs /tmp/main_pkg/sb3_slamirl/envs && cp -r /tmp/main/policies /tmp/main_pkg/sb3_slamirl/policies
    (cd /tmp && PYTHONPATH=/tmp/main_pkg python "$OLDPWD/scripts/compare_renders.py" save /tmp/renders_main)
    python scripts/compare_renders.py save /tmp/renders_mine
    python scripts/compare_renders.py compare /tmp/renders_main /tmp/renders_mine

``save`` writes, per map (map1-map4, textureless) and resolution (320x240, 160x120), the RGB images
at the start and 11 seeded free poses and the depth at 3 of them as ``.npy``, and the maps'
fingerprints (``save`` prints which code it ran); ``compare`` prints each array as identical or
not, and exits 1 when any differs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

MAPS = ("map1", "map2", "map3", "map4", "textureless")
RESOLUTIONS = ((320, 240), (160, 120))


def save(out: Path) -> None:
    """Render every map of :data:`MAPS` at :data:`RESOLUTIONS` into ``out``."""
    import sb3_slamirl
    from sb3_slamirl.envs.maps import make_map
    from sb3_slamirl.envs.world import CameraWorld

    print(f"code: {Path(sb3_slamirl.__file__).parent}")
    out.mkdir(parents=True, exist_ok=True)
    fingerprints = {}
    for name in MAPS:
        spec = make_map(name)
        free = np.argwhere(~spec.occupancy)
        rng = np.random.default_rng(7)
        poses = [spec.starts["S"]] + [
            (*spec.cell_to_world(*free[k]), float(rng.uniform(-math.pi, math.pi)))
            for k in rng.integers(0, len(free), 11)
        ]
        for width, height in RESOLUTIONS:
            with CameraWorld(spec, width, height) as world:
                np.save(out / f"{name}_{width}.npy", np.stack([world.render(*p) for p in poses]))
                np.save(out / f"{name}_{width}_depth.npy", np.stack([world.render_depth(*p) for p in poses[:3]]))
        fingerprints[name] = spec.fingerprint()
    (out / "fingerprints.json").write_text(json.dumps(fingerprints, indent=1))


def compare(a: Path, b: Path) -> bool:
    """Print whether each array and the fingerprints of ``a`` and ``b`` are identical; True when all are."""
    same = True
    for path in sorted(a.glob("*.npy")):
        x, y = np.load(path), np.load(b / path.name)
        equal = x.shape == y.shape and np.array_equal(x, y)
        same &= equal
        print(f"{path.name}: {'identical' if equal else f'{int((x != y).sum())} values differ'}")
    equal = json.loads((a / "fingerprints.json").read_text()) == json.loads((b / "fingerprints.json").read_text())
    print(f"fingerprints: {'identical' if equal else 'differ'}")
    return same and equal


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("save").add_argument("out", type=Path)
    cmp = sub.add_parser("compare")
    cmp.add_argument("a", type=Path)
    cmp.add_argument("b", type=Path)
    args = parser.parse_args()
    if args.command == "save":
        save(args.out)
    else:
        sys.exit(0 if compare(args.a, args.b) else 1)


if __name__ == "__main__":
    main()
