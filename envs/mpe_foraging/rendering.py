"""Drawing one world: an RGB array from numpy alone, a PNG writer from the standard library, and a pygame
window for ``render_mode="human"`` (pygame is optional: ``pip install maac-sb3[render]``).

Colours follow the paper's figures: a blue-grey nest and resources, grey agents that turn blue while
holding, dark blue blocks.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from .config import ForagingConfig
from .core import WorldState

BACKGROUND = (255, 255, 255)
WALL = (60, 60, 60)
NEST = (150, 165, 180)
RESOURCE = (95, 115, 140)
AGENT = (128, 128, 128)
AGENT_HOLDING = (40, 90, 220)
BLOCK = (20, 40, 110)


def _disc(img: np.ndarray, cx: float, cy: float, r: float, colour) -> None:
    h, w = img.shape[:2]
    x0, x1 = max(int(cx - r - 1), 0), min(int(cx + r + 2), w)
    y0, y1 = max(int(cy - r - 1), 0), min(int(cy + r + 2), h)
    if x0 >= x1 or y0 >= y1:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    mask = (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= r * r
    img[y0:y1, x0:x1][mask] = colour


def render_rgb(config: ForagingConfig, state: WorldState, b: int = 0, size: int = 600) -> np.ndarray:
    """(size, size, 3) uint8 picture of world ``b``, +y up."""
    img = np.empty((size, size, 3), np.uint8)
    img[:] = BACKGROUND
    half = config.arena_half_size_m
    scale = size / (2 * half)

    def px(x, y):
        return (x + half) * scale, (half - y) * scale

    img[:2], img[-2:], img[:, :2], img[:, -2:] = WALL, WALL, WALL, WALL
    _disc(img, *px(0.0, 0.0), config.nest_radius_m * scale, NEST)
    for bx, by in state.blocks[b]:
        _disc(img, *px(bx, by), config.block_radius_m * scale, BLOCK)
    r_res = max(config.resource_radius_m * scale, 1.2)
    for m in np.flatnonzero(state.res_status[b] == 0):
        _disc(img, *px(*state.res_pos[b, m]), r_res, RESOURCE)
    for i, (x, y) in enumerate(state.pos[b]):
        holding = state.held[b, i] >= 0
        _disc(img, *px(x, y), max(config.agent_radius_m * scale, 2.0), AGENT_HOLDING if holding else AGENT)
    return img


def write_png(path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 array as a PNG file (no imaging library needed)."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    with open(path, "wb") as fh:
        fh.write(png)


class HumanWindow:
    """A pygame window showing frames; created on first use."""

    def __init__(self, size: int, fps: int = 30):
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the optional extra
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(
                'render_mode="human" needs pygame: pip install "maac-sb3[render]" (or pygame-ce)'
            ) from exc
        self._pg = pygame
        pygame.init()
        pygame.display.init()
        self.screen = pygame.display.set_mode((size, size))
        pygame.display.set_caption("mpe_foraging")
        self.clock = pygame.time.Clock()
        self.fps = fps

    def show(self, rgb: np.ndarray) -> None:
        pg = self._pg
        pg.event.pump()
        surf = pg.surfarray.make_surface(np.transpose(rgb, (1, 0, 2)))
        self.screen.blit(surf, (0, 0))
        pg.display.flip()
        self.clock.tick(self.fps)

    def close(self) -> None:
        self._pg.display.quit()
        self._pg.quit()


def render_view(view):
    """render() of a single-world view (attributes config, world, render_mode, render_size, _window): the frame
    for "rgb_array", a window update for "human", None without a render mode."""
    if view.render_mode is None:
        return None
    frame = render_rgb(view.config, view.world.state, 0, view.render_size)
    if view.render_mode == "rgb_array":
        return frame
    if view._window is None:
        view._window = HumanWindow(view.render_size, view.metadata["render_fps"])
    view._window.show(frame)
    return None
