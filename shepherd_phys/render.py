"""Off-screen OpenCV renderer: one RGB frame of the paddock, flock, dog, target and trails.

OpenCV is imported inside the methods that need it, so ``import shepherd_phys`` stays light
(training workers never load cv2). The static layer (grass, fences, obstacles, target) is
drawn once per renderer and copied for every frame; only the moving parts are redrawn.
World coordinates have y pointing up; the image is flipped so that y = 0 is its bottom row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from shepherd_phys.config import Polygon, Segment, ShepherdConfig

# Colours are RGB (frames are RGB; cv2 only sees numbers).
GRASS = (124, 168, 92)
FENCE = (92, 64, 40)
OBSTACLE = (110, 80, 55)
TARGET_FILL = (236, 214, 120)
TARGET_EDGE = (176, 140, 30)
SHEEP_FILL = (250, 250, 244)
SHEEP_EDGE = (70, 70, 70)
DOG = (200, 30, 40)
DOG_TRAIL = (235, 60, 50)
GCM = (30, 80, 210)
GCM_TRAIL = (40, 90, 235)
HUD_TEXT = (255, 255, 255)
HUD_BOX = (25, 25, 25)
SUCCESS = (120, 240, 120)

MIN_SHEEP_PIXELS = 3.0
"""Smallest drawn sheep radius at 600 px (scaled with the image): true to scale a sheep is
2 px wide, which reads as noise; bodies are drawn bigger rather than invisible."""

SHIFT = 4
"""Fixed-point bits for cv2 drawing: coordinates are passed multiplied by 2**SHIFT, so
antialiased shapes sit at sub-pixel positions instead of jumping from pixel to pixel."""


@dataclass(frozen=True)
class _Stamp:
    """An antialiased disc as pixel offsets from its centre and their coverage (0-255)."""

    dy: np.ndarray
    dx: np.ndarray
    coverage: np.ndarray
    half: int
    """Half-width of the square the disc fits in, in pixels."""


class Renderer:
    """Draws a :class:`~shepherd_phys.env.ShepherdEnv` state as a ``(size, size, 3)`` uint8 RGB image.

    Reads only ``config``, ``sheep_positions``, ``dog_position``, ``target``, ``gcm``,
    ``step_count``, ``last_reward``, ``episode_return``, ``success``, ``dog_trail`` and
    ``gcm_trail`` from the env, so any object with those attributes can be drawn.
    """

    def __init__(self, config: ShepherdConfig, size: int = 600) -> None:
        if size < 64:
            raise ValueError(f"size must be at least 64 pixels, got {size}")
        self.config = config
        self.size = int(size)
        self.scale = self.size / config.task.paddock_size
        """Pixels per world unit."""
        self._background: np.ndarray | None = None
        self._background_target: tuple[float, float] | None = None
        self._stamps: tuple[_Stamp, _Stamp] | None = None

    # -- coordinates -------------------------------------------------------------------

    def _to_pixels(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 2) to fixed-point pixel coordinates (x right, y down) as int32."""
        points = np.asarray(points, dtype=np.float64)
        px = np.empty(points.shape, dtype=np.float64)
        px[..., 0] = points[..., 0] * self.scale
        px[..., 1] = self.size - points[..., 1] * self.scale
        return np.rint(px * (1 << SHIFT)).astype(np.int32)

    def _radius(self, world_radius: float, minimum: float = 1.0) -> int:
        """A world length as a fixed-point pixel radius, at least ``minimum`` pixels."""
        return int(round(max(world_radius * self.scale, minimum) * (1 << SHIFT)))

    def _thickness(self, world_width: float, minimum: int = 1) -> int:
        """A world width as an integer pixel line thickness (cv2 thickness takes no shift)."""
        return max(minimum, int(round(world_width * self.scale)))

    # -- static layer --------------------------------------------------------------------

    def _draw_background(self, target: tuple[float, float]) -> np.ndarray:
        """Grass, grid, obstacles, target zone and fence, drawn once."""
        import cv2

        img = np.empty((self.size, self.size, 3), dtype=np.uint8)
        img[:] = GRASS
        task = self.config.task
        # A faint 25-unit grid gives a sense of scale without drawing attention.
        grid = tuple(int(c * 0.93) for c in GRASS)
        for v in np.arange(25.0, task.paddock_size, 25.0):
            a, b = self._to_pixels(np.array([[v, 0.0], [v, task.paddock_size]]))
            cv2.line(img, tuple(a), tuple(b), grid, 1, cv2.LINE_AA, SHIFT)
            a, b = self._to_pixels(np.array([[0.0, v], [task.paddock_size, v]]))
            cv2.line(img, tuple(a), tuple(b), grid, 1, cv2.LINE_AA, SHIFT)

        centre = tuple(self._to_pixels(np.asarray(target)))
        zone = self._radius(task.success_radius)
        overlay = img.copy()
        cv2.circle(overlay, centre, zone, TARGET_FILL, -1, cv2.LINE_AA, SHIFT)
        cv2.addWeighted(overlay, 0.55, img, 0.45, 0.0, dst=img)
        cv2.circle(img, centre, zone, TARGET_EDGE, 2, cv2.LINE_AA, SHIFT)
        arm = self._radius(1.5, minimum=3.0)
        for dx, dy in ((arm, arm), (arm, -arm)):
            cv2.line(img, (centre[0] - dx, centre[1] - dy), (centre[0] + dx, centre[1] + dy),
                     TARGET_EDGE, 2, cv2.LINE_AA, SHIFT)

        for obstacle in task.obstacles:
            if isinstance(obstacle, Segment):
                a, b = self._to_pixels(np.array([obstacle.a, obstacle.b]))
                width = self._thickness(2.0 * obstacle.radius, minimum=3)
                cv2.line(img, tuple(a), tuple(b), OBSTACLE, width, cv2.LINE_AA, SHIFT)
            elif isinstance(obstacle, Polygon):
                pts = self._to_pixels(np.asarray(obstacle.vertices))
                cv2.fillPoly(img, [pts], OBSTACLE, cv2.LINE_AA, SHIFT)
                cv2.polylines(img, [pts], True, FENCE, 2, cv2.LINE_AA, SHIFT)
            else:
                raise TypeError(f"cannot draw obstacle of type {type(obstacle).__name__}")

        # The paddock fence: its inner edge is the world boundary.
        fence = max(3, self.size // 120)
        cv2.rectangle(img, (0, 0), (self.size - 1, self.size - 1), FENCE, 2 * fence)
        return img

    def _background_for(self, target: tuple[float, float]) -> np.ndarray:
        """The cached static layer, redrawn only if the env's target moved."""
        if self._background is None or self._background_target != target:
            self._background = self._draw_background(target)
            self._background_target = target
        return self._background

    # -- moving parts --------------------------------------------------------------------

    def _draw_trail(self, img: np.ndarray, trail: list[np.ndarray], colour: tuple[int, int, int]) -> None:
        import cv2

        if len(trail) < 2:
            return
        pts = self._to_pixels(np.asarray(trail))
        # Thickness 1: a 2-px AA polyline costs ~10x more (1.4 ms for 1000 points).
        cv2.polylines(img, [pts], False, colour, max(1, self.size // 500), cv2.LINE_AA, SHIFT)

    def _sheep_stamps(self) -> tuple[_Stamp, _Stamp]:
        """Antialiased coverage of the sheep's dark rim disc and light fill disc.

        Drawn once here rather than as two cv2 AA circles per sheep per frame, which cost
        ~7 ms for 1000 sheep; stamping all sheep at once with numpy costs ~1-2 ms.
        """
        if self._stamps is None:
            import cv2

            radius = self._radius(self.config.sheep.radius, minimum=self.size * MIN_SHEEP_PIXELS / 600)
            half = radius // (1 << SHIFT) + 3
            centre = (half << SHIFT, half << SHIFT)
            stamps = []
            for r in (radius + (1 << SHIFT), radius):
                canvas = np.zeros((2 * half + 1, 2 * half + 1), dtype=np.uint8)
                cv2.circle(canvas, centre, r, 255, -1, cv2.LINE_AA, SHIFT)
                dy, dx = np.nonzero(canvas)
                # Ascending coverage: where sheep overlap, the last (largest) value is kept.
                order = np.argsort(canvas[dy, dx], kind="stable")
                dy, dx = dy[order], dx[order]
                stamps.append(_Stamp(dy - half, dx - half, canvas[dy, dx], half))
            self._stamps = (stamps[0], stamps[1])
        return self._stamps

    def _draw_sheep(self, img: np.ndarray, positions: np.ndarray) -> None:
        """Stamp every sheep's rim, then every sheep's fill, into the flock's bounding box."""
        import cv2

        if len(positions) == 0:
            return
        rim, fill = self._sheep_stamps()
        centres = (self._to_pixels(positions) + (1 << (SHIFT - 1))) >> SHIFT
        x0 = max(int(centres[:, 0].min()) - rim.half, 0)
        y0 = max(int(centres[:, 1].min()) - rim.half, 0)
        x1 = min(int(centres[:, 0].max()) + rim.half + 1, img.shape[1])
        y1 = min(int(centres[:, 1].max()) + rim.half + 1, img.shape[0])
        if x1 <= x0 or y1 <= y0:
            return
        roi = img[y0:y1, x0:x1]
        h, w = roi.shape[:2]
        for stamp, colour in ((rim, SHEEP_EDGE), (fill, SHEEP_FILL)):
            # (offset, sheep) order so each coverage level is written for all sheep in turn.
            ys = (stamp.dy[:, None] + (centres[None, :, 1] - y0)).ravel()
            xs = (stamp.dx[:, None] + (centres[None, :, 0] - x0)).ravel()
            keep = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
            mask = np.zeros(h * w, dtype=np.uint8)
            mask[(ys * w + xs)[keep]] = np.repeat(stamp.coverage, len(centres))[keep]
            mask3 = cv2.merge([mask.reshape(h, w)] * 3)
            solid = np.empty_like(roi)
            solid[:] = colour
            front = cv2.multiply(solid, mask3, scale=1 / 255)
            back = cv2.multiply(roi, cv2.bitwise_not(mask3), scale=1 / 255)
            cv2.add(front, back, dst=roi)

    def _draw_hud(self, img: np.ndarray, env: Any) -> None:
        """Step, last reward, return, success and a colour legend in a translucent box at the
        bottom right, the corner a flock driven from the top right to the bottom left visits least."""
        import cv2

        font = cv2.FONT_HERSHEY_SIMPLEX
        font_scale = self.size / 1100.0
        thickness = max(1, round(self.size / 500))
        lines = [
            (f"step {env.step_count}/{self.config.task.max_steps}", HUD_TEXT),
            (f"reward {env.last_reward:+.1f}  return {env.episode_return:+.1f}", HUD_TEXT),
            ("SUCCESS" if env.success else "herding...", SUCCESS if env.success else HUD_TEXT),
        ]
        legend = (("dog", DOG), ("GCM", GCM_TRAIL), ("sheep", SHEEP_FILL), ("target", TARGET_FILL))
        (_, text_h), baseline = cv2.getTextSize("Ag", font, font_scale, thickness)
        line_h = text_h + baseline + max(2, self.size // 150)
        pad = max(4, self.size // 100)
        dot = max(3, text_h // 2)
        # Width from the widest text the HUD can show, so the box does not jitter in videos.
        widest = (f"step {self.config.task.max_steps}/{self.config.task.max_steps}", "reward +88.8  return -888.8")
        small = font_scale * 0.85
        legend_width = sum(
            2 * dot + pad // 2 + cv2.getTextSize(t, font, small, thickness)[0][0] + pad for t, _ in legend
        ) - pad
        width = max(legend_width, *(cv2.getTextSize(t, font, font_scale, thickness)[0][0] for t in widest))
        x1 = y1 = self.size - max(3, self.size // 120) - 4
        x0, y0 = x1 - width - 2 * pad, y1 - (len(lines) + 1) * line_h - pad
        roi = img[y0:y1, x0:x1]
        roi[:] = (roi * 0.4 + np.array(HUD_BOX) * 0.6).astype(np.uint8)
        for i, (text, colour) in enumerate(lines):
            y = y0 + pad + text_h + i * line_h
            cv2.putText(img, text, (x0 + pad, y), font, font_scale, colour, thickness, cv2.LINE_AA)
        x, y = x0 + pad, y0 + pad + text_h + len(lines) * line_h
        for text, colour in legend:
            cv2.circle(img, (x + dot, y - text_h // 2), dot, colour, -1, cv2.LINE_AA)
            x += 2 * dot + pad // 2
            cv2.putText(img, text, (x, y), font, small, HUD_TEXT, thickness, cv2.LINE_AA)
            x += cv2.getTextSize(text, font, small, thickness)[0][0] + pad

    def draw(self, env: Any) -> np.ndarray:
        """Render the env's current state as a new ``(size, size, 3)`` uint8 RGB array."""
        import cv2

        target = np.asarray(env.target, dtype=np.float64)
        img = self._background_for((float(target[0]), float(target[1]))).copy()
        self._draw_trail(img, env.gcm_trail, GCM_TRAIL)
        self._draw_trail(img, env.dog_trail, DOG_TRAIL)
        self._draw_sheep(img, np.asarray(env.sheep_positions))

        gcm = tuple(self._to_pixels(np.asarray(env.gcm)))
        arm = self._radius(1.6, minimum=4.0)
        cv2.line(img, (gcm[0] - arm, gcm[1]), (gcm[0] + arm, gcm[1]), GCM, 2, cv2.LINE_AA, SHIFT)
        cv2.line(img, (gcm[0], gcm[1] - arm), (gcm[0], gcm[1] + arm), GCM, 2, cv2.LINE_AA, SHIFT)
        cv2.circle(img, gcm, arm // 2, GCM, 2, cv2.LINE_AA, SHIFT)

        dog = tuple(self._to_pixels(np.asarray(env.dog_position)))
        dog_radius = self._radius(self.config.dog.radius, minimum=self.size / 100)
        cv2.circle(img, dog, dog_radius + (1 << SHIFT), (40, 10, 10), -1, cv2.LINE_AA, SHIFT)
        cv2.circle(img, dog, dog_radius, DOG, -1, cv2.LINE_AA, SHIFT)

        self._draw_hud(img, env)
        return img
