"""Drawing the corridor with pygame, for `CorridorEnv.render` (Gymnasium's classic-control way).

The corridor is drawn to scale, y up (the far end at the top): walls, the reward area, any
obstacle discs the geometry has (`geometry.obstacles`, [x, y, radius] each), the start disc, the
episode's trail, and the robot as a disc with a line from its centre along its heading.
"""

from __future__ import annotations

import math
import os

import numpy as np

INSTALL_PYGAME = "rendering needs pygame: pip install 'corridor-rl[drive]'"

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
try:
    import pygame  # noqa: E402 (after the variable that silences its greeting)
except ImportError as ex:  # an extra, as Gymnasium's classic-control one
    raise ImportError(f"{INSTALL_PYGAME} ({ex})") from None

CORRIDOR_PIXELS = 600  # the corridor's length on screen; its width follows, to scale
MARGIN = 12  # px around the corridor, where the walls are drawn
WALL_PIXELS = 4  # wall thickness, drawn outside the corridor so it never hides the robot

BACKGROUND = (255, 255, 255)
OUTSIDE = (225, 225, 225)
WALL = (38, 38, 38)
REWARD = (184, 224, 176)  # plotting.REWARD_COLOR
OBSTACLE = (120, 120, 120)
START = (150, 150, 150)
TRAIL = (120, 170, 225)
ROBOT = (31, 119, 180)  # matplotlib's C0, as in the figures
HEADING = (200, 30, 30)


def obstacles_of(geometry) -> list[tuple[float, float, float]]:
    """(x, y, radius) of every obstacle disc; none when the geometry has no obstacles."""
    discs = getattr(geometry, "obstacles", None)  # an (n, 3) array in kernels.Geometry
    return [] if discs is None else [tuple(float(v) for v in o) for o in discs]


class CorridorRenderer:
    """Draws poses of one corridor; `draw` returns an (H, W, 3) uint8 array."""

    def __init__(self, geometry, start: tuple[float, float]):
        self.geometry = geometry
        self.start = start
        self.scale = CORRIDOR_PIXELS / geometry.length
        self.size = (
            round(geometry.width * self.scale) + 2 * MARGIN,
            round(geometry.length * self.scale) + 2 * MARGIN,
        )
        self._screen = None
        self._clock = None

    def to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """Corridor coordinates (y up) to pixel coordinates (column, row; rows go down)."""
        return MARGIN + x * self.scale, MARGIN + (self.geometry.length - y) * self.scale

    def draw(self, pose, trail=()) -> np.ndarray:
        g, s = self.geometry, self.scale
        surface = pygame.Surface(self.size)
        surface.fill(OUTSIDE)
        inside = pygame.Rect(MARGIN, MARGIN, round(g.width * s), round(g.length * s))
        surface.fill(BACKGROUND, inside)
        surface.fill(REWARD, pygame.Rect(MARGIN, MARGIN, inside.width, round(g.reward_depth * s)))
        surface.set_clip(inside)  # an obstacle may reach into a wall: only its inside shows
        for cx, cy, radius in obstacles_of(g):
            pygame.draw.circle(surface, OBSTACLE, self.to_pixel(cx, cy), radius * s)
        surface.set_clip(None)
        pygame.draw.rect(
            surface, WALL, inside.inflate(2 * WALL_PIXELS, 2 * WALL_PIXELS), WALL_PIXELS
        )
        pygame.draw.circle(surface, START, self.to_pixel(*self.start), g.robot_radius * s, 1)
        points = [self.to_pixel(x, y) for x, y, _ in trail]
        if len(points) >= 2:
            pygame.draw.lines(surface, TRAIL, False, points, 2)
        x, y, heading = pose
        centre = tuple(round(v) for v in self.to_pixel(x, y))  # pygame would truncate
        radius = g.robot_radius * s
        pygame.draw.circle(surface, ROBOT, centre, radius)
        tip = (centre[0] + radius * math.cos(heading), centre[1] - radius * math.sin(heading))
        pygame.draw.line(surface, HEADING, centre, tip, 2)
        return np.ascontiguousarray(pygame.surfarray.array3d(surface).swapaxes(0, 1))

    def show(self, frame: np.ndarray, fps: int) -> None:
        """Show a frame in a window, at most `fps` frames a second."""
        if self._screen is None:
            pygame.display.init()
            pygame.display.set_caption("corridor-rl")
            self._screen = pygame.display.set_mode(self.size)
            self._clock = pygame.time.Clock()
        self._screen.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(fps)

    def close(self) -> None:
        if self._screen is not None:
            pygame.display.quit()
            self._screen = None
