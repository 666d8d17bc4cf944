"""Draw each map's floor plan next to the camera's view from its start, for docs/env.md.

python scripts/draw_maps.py                # writes docs/img/map_<name>.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Rectangle

from sb3_slamirl.envs import CameraWorld, make_map
from sb3_slamirl.envs.textures import TEXTURES


def draw(name: str, out_dir: Path, seed: int) -> Path:
    """Write ``out_dir/map_<name>.png``: floor plan (textured walls coloured, plain walls grey) and view from S.

    :param name: map name.
    :param out_dir: folder of the PNG.
    :param seed: seed of the ``random`` map.
    """
    spec = make_map(name, seed=seed)
    with CameraWorld(spec, 320, 240) as world:
        view = world.render(*spec.starts["S"])
    fig, (plan, cam) = plt.subplots(1, 2, figsize=(8, 3.2), gridspec_kw={"width_ratios": [1, 1.1]})
    xmin, xmax, ymin, ymax = spec.bounds
    checker = spec.floor_texture is not None and not TEXTURES[spec.floor_texture].low_texture
    plan.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, color="#d8e8d0" if checker else "#eeeeee"))
    for patch in spec.floor_patches:
        x0, x1, y0, y1 = patch.bounds
        plain = patch.texture is None or TEXTURES[patch.texture].low_texture
        plan.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="#eeeeee" if plain else "#d8e8d0"))
    for wall in spec.walls:
        (ax, ay), (bx, by) = wall.start, wall.end
        for s0, s1, texture in wall.pieces():  # a wall of texture_density < 1 alternates posters and plain
            plain = texture is None or TEXTURES[texture].low_texture
            f0, f1 = s0 / wall.length, s1 / wall.length
            xs, ys = (ax + f0 * (bx - ax), ax + f1 * (bx - ax)), (ay + f0 * (by - ay), ay + f1 * (by - ay))
            plan.plot(xs, ys, color="#999999" if plain else "#c0392b", lw=1.5 if plain else 3, solid_capstyle="butt")
    for label, (x, y, *_) in [*spec.starts.items(), *spec.goals.items()]:
        plan.plot(x, y, "o", color="#2e86de" if label.startswith("S") else "#27ae60", ms=9)
        plan.annotate(label, (x, y), ha="center", va="center", fontsize=6, color="white", weight="bold")
    plan.set_aspect("equal")
    plan.set_xlim(xmin - 0.3, xmax + 0.3)
    plan.set_ylim(ymin - 0.3, ymax + 0.3)
    plan.set_title(f"{name}: textured walls red, plain grey; checker floor green", fontsize=8)
    plan.tick_params(labelsize=6)
    cam.imshow(view)
    cam.set_axis_off()
    cam.set_title("camera view from S (320x240, 60° HFOV, 0.45 m high)", fontsize=8)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"map_{name}.png"
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/img"))
    parser.add_argument("--seed", type=int, default=0, help="seed of the random map")
    args = parser.parse_args()
    for name in ("map1", "map2", "map3", "map4", "random"):
        print(draw(name, args.out, args.seed))


if __name__ == "__main__":
    main()
