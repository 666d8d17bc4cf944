"""Procedural textures for walls and floors, generated in numpy/OpenCV and cached as PNG files.

Every texture is a deterministic function of its name, so worlds in different processes see the
same pixels. Textured names give a feature tracker plenty of corners; each is drawn from its own
seed, so two walls never carry identical copies that a tracker could confuse. ``plain_*`` names
are low-texture: smooth, low-contrast shading with no corners, where monocular tracking starves.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

_VERSION = 2
"""Bump when a generator changes, so stale cached PNGs are not reused."""

WALL_TEXTURE_SIZE_M = (4.0, 2.5)
"""Physical (width, height) in metres one wall texture image covers (1024 × 640 px: ≈ 4 mm/texel)."""

FLOOR_TEXTURE_SIZE_M = (8.0, 8.0)
"""Physical (width, height) in metres one floor texture image covers (1024 × 1024 px: ≈ 8 mm/texel)."""


@dataclass(frozen=True)
class TextureInfo:
    """A generated texture: how to draw it and how large it is in the world.

    :param generator: ``seed -> uint8 (H, W, 3)`` RGB image.
    :param seed: the generator's seed.
    :param size_m: physical ``(width, height)`` in metres the image covers before it repeats.
    :param low_texture: True for textures with (almost) no trackable corners.
    :param line_spacing_m: a floor texture that draws straight lines along x and y at the multiples of
        this many metres from the world's origin (a checkerboard's squares), where a robot that knows the
        floor plan can see where it stands; None: no such lines.
    """

    generator: Callable[[int], np.ndarray]
    seed: int
    size_m: tuple[float, float]
    low_texture: bool
    line_spacing_m: float | None = None


def _rng_color(rng: np.random.Generator, low: int = 0, high: int = 256) -> tuple[int, int, int]:
    return tuple(int(c) for c in rng.integers(low, high, size=3))


def _poster(seed: int) -> np.ndarray:
    """A busy collage of shapes, strokes and glyph-like marks: corners at many scales."""
    rng = np.random.default_rng(seed)
    h, w = 640, 1024
    img = np.empty((h, w, 3), np.uint8)
    img[:] = _rng_color(rng, 60, 200)
    for _ in range(70):
        kind = rng.integers(4)
        color = _rng_color(rng)
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        size = int(rng.integers(12, 110))
        if kind == 0:
            cv2.rectangle(img, (x, y), (x + size, y + int(rng.integers(12, 110))), color, -1)
        elif kind == 1:
            cv2.circle(img, (x, y), size // 2, color, -1)
        elif kind == 2:
            pts = rng.integers(-size, size, size=(int(rng.integers(3, 6)), 2)) + np.array([x, y])
            cv2.fillPoly(img, [pts.astype(np.int32)], color)
        else:
            cv2.line(img, (x, y), (x + int(rng.integers(-150, 150)), y + int(rng.integers(-150, 150))), color, 5)
    for _ in range(30):
        text = "".join(chr(int(c)) for c in rng.integers(65, 91, size=int(rng.integers(2, 6))))
        org = (int(rng.integers(0, w - 100)), int(rng.integers(30, h)))
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, float(rng.uniform(0.8, 2.0)), _rng_color(rng), 3)
    return cv2.GaussianBlur(img, (3, 3), 0)


def _bricks(seed: int) -> np.ndarray:
    """Staggered bricks with per-brick colour and mortar lines, marked so no two stretches look alike."""
    rng = np.random.default_rng(seed)
    h, w = 640, 1024
    img = np.empty((h, w, 3), np.uint8)
    img[:] = (200, 200, 195)
    base = np.array(_rng_color(rng, 90, 200), dtype=float)
    brick_w, brick_h = int(rng.integers(90, 140)), int(rng.integers(40, 60))
    for row, y in enumerate(range(0, h, brick_h)):
        offset = (brick_w // 2) * (row % 2)
        for x in range(-offset, w, brick_w):
            color = np.clip(base + rng.normal(0, 28, 3), 0, 255)
            cv2.rectangle(img, (x + 3, y + 3), (x + brick_w - 3, y + brick_h - 3), tuple(color.tolist()), -1)
    # Bricks alone repeat: stencilled marks and smooth (not per-texel, which would flicker) stains
    # make every stretch of the wall distinct.
    for _ in range(25):
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        if rng.random() < 0.5:
            cv2.circle(img, (x, y), int(rng.integers(8, 40)), _rng_color(rng), -1)
        else:
            text = "".join(chr(int(c)) for c in rng.integers(65, 91, size=int(rng.integers(2, 5))))
            cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, float(rng.uniform(1.0, 2.2)), _rng_color(rng), 4)
    stains = cv2.resize(rng.normal(0, 18, (10, 16)), (w, h), interpolation=cv2.INTER_CUBIC)[..., None]
    return np.clip(img + stains, 0, 255).astype(np.uint8)


CHECKER_SQUARES = 16
"""Squares along each side of a checker texture: 0.5 m squares on :data:`FLOOR_TEXTURE_SIZE_M`."""


def _checker(seed: int) -> np.ndarray:
    """Floor checkerboard (0.5 m squares) with per-square tint and speckle, so squares differ."""
    rng = np.random.default_rng(seed)
    n, px = CHECKER_SQUARES, 64
    img = np.empty((n * px, n * px, 3), np.uint8)
    dark, light = np.array(_rng_color(rng, 30, 80), float), np.array(_rng_color(rng, 170, 230), float)
    for i in range(n):
        for j in range(n):
            color = (light if (i + j) % 2 else dark) + rng.normal(0, 18, 3)
            img[i * px : (i + 1) * px, j * px : (j + 1) * px] = np.clip(color, 0, 255)
    for _ in range(120):
        cv2.circle(
            img, tuple(int(v) for v in rng.integers(0, n * px, 2)), int(rng.integers(3, 10)), _rng_color(rng), -1
        )
    return img


def _plain(color: tuple[int, int, int]) -> Callable[[int], np.ndarray]:
    """A flat colour with smooth, low-contrast shading: no corners for FAST to find."""

    def generate(seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        shading = cv2.resize(rng.normal(0, 3.0, (5, 8)), (1024, 640), interpolation=cv2.INTER_CUBIC)
        return np.clip(np.array(color, float) + shading[..., None], 0, 255).astype(np.uint8)

    return generate


TEXTURES: dict[str, TextureInfo] = {
    **{f"poster{i}": TextureInfo(_poster, 100 + i, WALL_TEXTURE_SIZE_M, False) for i in range(12)},
    **{f"brick{i}": TextureInfo(_bricks, 200 + i, WALL_TEXTURE_SIZE_M, False) for i in range(4)},
    **{
        f"checker{i}": TextureInfo(
            _checker, 300 + i, FLOOR_TEXTURE_SIZE_M, False, FLOOR_TEXTURE_SIZE_M[0] / CHECKER_SQUARES
        )
        for i in range(3)
    },
    "plain_white": TextureInfo(_plain((225, 225, 220)), 400, WALL_TEXTURE_SIZE_M, True),
    "plain_grey": TextureInfo(_plain((150, 150, 150)), 401, WALL_TEXTURE_SIZE_M, True),
    "plain_beige": TextureInfo(_plain((205, 190, 160)), 402, WALL_TEXTURE_SIZE_M, True),
    "plain_floor": TextureInfo(_plain((120, 115, 110)), 403, FLOOR_TEXTURE_SIZE_M, True),
}
"""Every texture name a map may use."""


def texture_image(name: str) -> np.ndarray:
    """The RGB image of texture ``name``.

    :param name: a key of :data:`TEXTURES`.
    :return: uint8 array (H, W, 3).
    """
    info = _info(name)
    return info.generator(info.seed)


def texture_path(name: str, cache_dir: str | None = None) -> str:
    """Path of the cached PNG of texture ``name``, generating it on first use.

    :param name: a key of :data:`TEXTURES`.
    :param cache_dir: folder for the PNGs; defaults to ``$SB3_SLAMIRL_TEXTURE_CACHE`` or a folder
        under the system temp dir.
    :return: absolute path of the PNG file.
    """
    _info(name)
    cache_dir = (
        cache_dir
        or os.environ.get("SB3_SLAMIRL_TEXTURE_CACHE")
        or os.path.join(tempfile.gettempdir(), "sb3_slamirl_textures")
    )
    path = os.path.join(cache_dir, f"{name}_v{_VERSION}.png")
    if not os.path.exists(path):
        os.makedirs(cache_dir, exist_ok=True)
        # Write then rename, so parallel workers never load a half-written file.
        fd, tmp = tempfile.mkstemp(suffix=".png", dir=cache_dir)
        os.close(fd)
        if not cv2.imwrite(tmp, cv2.cvtColor(texture_image(name), cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write texture {name!r} to {tmp}")
        os.replace(tmp, path)
    return path


def _info(name: str) -> TextureInfo:
    if name not in TEXTURES:
        raise ValueError(f"unknown texture {name!r}; valid textures: {sorted(TEXTURES)}")
    return TEXTURES[name]
