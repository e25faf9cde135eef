"""Drawing the swimmer: the chain, its centre-of-mass trail and the target direction (PIL).

``rgb_array`` frames are (H, W, 3) uint8 arrays. A ``human`` mode (a matplotlib window) is offered
only where a display exists, so headless machines never list it (Gymnasium's checker would try
to open it).
"""

from __future__ import annotations

import os
import sys

import numpy as np

__all__ = ["RENDER_MODES", "SwimmerRenderer", "has_display", "save_gif"]


def has_display() -> bool:
    """True where a window can be opened (X11 / Wayland on Linux; always on macOS / Windows)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


RENDER_MODES: tuple[str, ...] = ("rgb_array", "human") if has_display() else ("rgb_array",)

_BG = (250, 250, 252)
_BODY = (30, 60, 140)
_JOINT = (200, 70, 40)
_TRAIL = (120, 170, 120)
_TARGET = (200, 40, 40)
_GRID = (225, 228, 235)
_TEXT = (40, 40, 40)


class SwimmerRenderer:
    """Renders bodies of a :class:`~swimenv.envs.core.SwimmerCore`.

    :param core: the simulation core.
    :param width, height: frame size in pixels.
    :param view: width of the view in body lengths (the camera follows the centre of mass).
    """

    def __init__(self, core, *, width: int = 480, height: int = 360, view: float = 2.5, human: bool = False,
                 fps: int = 50) -> None:
        self.core = core
        self.width, self.height = int(width), int(height)
        self.scale = self.width / (view * core.chain.body.total_length)  # px per m
        self.trails: dict[int, list[np.ndarray]] = {}
        self.human = human
        self.fps = fps
        self._fig = None
        self._im = None

    def reset(self, i: int | None = None) -> None:
        if i is None:
            self.trails.clear()
        else:
            self.trails.pop(i, None)

    def draw(self, i: int = 0) -> np.ndarray:
        from PIL import Image, ImageDraw

        core = self.core
        n = core.n
        y = core.y[i]
        theta, com = y[:n], y[2 * n:2 * n + 2]
        trail = self.trails.setdefault(i, [])
        if core.steps[i] == 0:
            trail.clear()
        if np.all(np.isfinite(com)):
            trail.append(com.copy())
            if len(trail) > 5000:
                del trail[: len(trail) - 5000]
        img = Image.new("RGB", (self.width, self.height), _BG)
        d = ImageDraw.Draw(img)
        cx, cy = (com if np.all(np.isfinite(com)) else np.zeros(2))
        s, W, H = self.scale, self.width, self.height

        def px(x, yy):
            return (W / 2 + (x - cx) * s, H / 2 - (yy - cy) * s)

        # grid every 1 cm, fixed to the world so motion is visible
        step = 0.01
        x0 = np.floor((cx - W / 2 / s) / step) * step
        for gx in np.arange(x0, cx + W / 2 / s + step, step):
            d.line([px(gx, cy - H / s), px(gx, cy + H / s)], fill=_GRID)
        y0 = np.floor((cy - H / 2 / s) / step) * step
        for gy in np.arange(y0, cy + H / 2 / s + step, step):
            d.line([px(cx - W / s, gy), px(cx + W / s, gy)], fill=_GRID)
        if len(trail) > 1:
            d.line([px(*p) for p in trail], fill=_TRAIL, width=2)
        xs, ys = core.chain.joint_positions(theta[None], com[None])
        pts = [px(a, b) for a, b in zip(xs[0], ys[0])]
        if np.all(np.isfinite(np.asarray(pts))):
            d.line(pts, fill=_BODY, width=4, joint="curve")
            r = 2.5
            for p in pts[1:-1]:
                d.ellipse([p[0] - r, p[1] - r, p[0] + r, p[1] + r], fill=_JOINT)
            hx, hy = pts[-1]
            d.ellipse([hx - 4, hy - 4, hx + 4, hy + 4], outline=_BODY, width=2)
        # target direction arrow (top left)
        dirx = core.direction[0]
        ax, ay, L = 50.0, 30.0, 36.0
        tip = (ax + dirx * L / 2, ay)
        tail = (ax - dirx * L / 2, ay)
        d.line([tail, tip], fill=_TARGET, width=3)
        d.polygon([tip, (tip[0] - dirx * 9, ay - 6), (tip[0] - dirx * 9, ay + 6)], fill=_TARGET)
        vb = core.vbar()[i] @ core.direction
        d.text((12, 44), f"target {1e3 * core.cfg.target_speed:+.0f} mm/s", fill=_TEXT)
        d.text((12, H - 34), f"t = {core.t[i]:.3f} s", fill=_TEXT)
        d.text((12, H - 20), f"v_bar {1e3 * vb:.1f} mm/s (along target)", fill=_TEXT)
        if core.diverged[i]:
            d.text((W - 90, 12), "DIVERGED", fill=(200, 0, 0))
        frame = np.asarray(img, dtype=np.uint8)
        if self.human:
            self._show(frame)
        return frame

    def _show(self, frame: np.ndarray) -> None:  # pragma: no cover - needs a display
        import matplotlib.pyplot as plt

        if self._fig is None:
            plt.ion()
            self._fig, ax = plt.subplots()
            ax.axis("off")
            self._im = ax.imshow(frame)
        else:
            self._im.set_data(frame)
        self._fig.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._fig is not None:  # pragma: no cover - needs a display
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None


def save_gif(frames, path: str, fps: float) -> None:
    """Write frames (list of (H, W, 3) uint8) as a looping GIF."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    imgs = [Image.fromarray(f) for f in frames]
    duration = max(20, int(round(1000.0 / fps)))  # GIF timing resolution is 10 ms; browsers clamp < 20 ms
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=duration, loop=0, optimize=True)
