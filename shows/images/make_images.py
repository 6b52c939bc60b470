"""Draw the default show's three pictures with OpenCV: dragon, UESTC seal, firework.

Run from anywhere: ``python shows/images/make_images.py`` writes dragon.png, uestc.png and
firework.png beside this script (1000 x 1000 px colour PNGs, bright lines on black).

The pictures are drawn for drones: at the default show's 120 m size a pixel is 0.12 m
and the formation spacing (2.13 m) is about 18 px, so detail finer than that merges into
one line of drones. Each picture carries about 2.3 km of distinct edge line: at 2.13 m
the auto operator's (Canny's) edges hold 1090 (dragon), 1035 (uestc) and 1037 (firework)
points, so that 900 drones fit with 15 % or more to spare. The drawing is deterministic:
running this script again reproduces the PNGs byte for byte.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

SIZE = 1000
HERE = Path(__file__).resolve().parent


def rgb(r: int, g: int, b: int) -> tuple[int, int, int]:
    """OpenCV draws in BGR; the pictures are specified in RGB."""
    return (b, g, r)


def pts(a: np.ndarray) -> np.ndarray:
    return np.round(a).astype(np.int32).reshape(-1, 1, 2)


# ---------------------------------------------------------------- dragon

GREEN = rgb(20, 190, 70)
DARK_GREEN = rgb(0, 95, 35)
GOLD = rgb(255, 205, 40)
RED = rgb(235, 45, 35)
ORANGE = rgb(255, 130, 20)
WHITE = rgb(245, 245, 245)
CLOUD = rgb(120, 200, 255)


def _dragon_spine(t: np.ndarray) -> np.ndarray:
    """The body's centre line, head (t = 0, upper left) to tail (t = 1, lower right).

    Three runs, right, left and right again, far enough apart (about 300 px = 36 m at the
    default size) that the spines of one run never crowd the belly of the next.
    """
    from scipy.interpolate import CubicSpline

    knots = np.array(
        [
            [285, 300],
            [450, 215],
            [640, 225],
            [810, 300],
            [850, 420],
            [760, 520],
            [580, 545],
            [400, 555],
            [250, 620],
            [220, 740],
            [330, 835],
            [520, 850],
            [700, 800],
            [860, 840],
            [950, 930],
        ],
        dtype=np.float64,
    )
    u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))])
    spline = CubicSpline(u / u[-1], knots, axis=0)
    return spline(t)


def _normals(c: np.ndarray) -> np.ndarray:
    d = np.gradient(c, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.stack([d[:, 1], -d[:, 0]], axis=1)  # left of the direction of travel (upwards)


def draw_dragon() -> np.ndarray:
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    t = np.linspace(0.0, 1.0, 400)
    c = _dragon_spine(t)
    n = _normals(c)
    w = 96 * (1 - t) ** 0.6 + 16  # body width, px: thick neck, thin tail

    # clouds behind the dragon: scroll-like arcs over a base line
    for cx, cy, s in (
        (150, 850, 1.0),
        (560, 120, 0.8),
        (800, 900, 0.9),
        (110, 540, 0.6),
        (520, 420, 0.7),
        (560, 720, 0.8),
        (880, 120, 0.6),
        (60, 960, 0.5),
        (90, 90, 0.6),
        (930, 660, 0.45),
    ):
        for k, r in enumerate((60, 40)):
            cv2.ellipse(
                img,
                (int(cx + k * 55 * s), cy),
                (int(r * s * 1.3), int(r * s)),
                0,
                180,
                360,
                CLOUD,
                3,
            )
        cv2.line(img, (int(cx - 90 * s), cy), (int(cx + 150 * s), cy), CLOUD, 3)

    # legs with three claws, from the belly side
    for tl, reach in ((0.1, 75), (0.22, 60), (0.5, 70), (0.7, 45)):
        k = int(tl * (len(t) - 1))
        out = -n[k]
        root = c[k] + out * w[k] * 0.3
        knee = root + out * reach + np.array([0.0, 25.0])
        foot = knee + 50 * np.array([out[0] * 0.3 + 0.5, 0.8 * np.sign(out[1] + 0.3)])
        cv2.polylines(img, [pts(np.array([root, knee, foot]))], False, GREEN, 24, cv2.LINE_AA)
        for a in (-0.8, 0.0, 0.8):
            tip = foot + 40 * np.array([math.sin(a), math.cos(a)])
            cv2.line(img, tuple(pts(foot).ravel()), tuple(pts(tip).ravel()), GOLD, 5, cv2.LINE_AA)

    # dorsal spines: red flames along the back
    for k in range(8, len(t) - 10, 12):
        base = c[k] + n[k] * w[k] * 0.45
        tip = base + n[k] * (w[k] * 0.5 + 22) + (c[k + 6] - c[k]) * 0.8
        back = c[k + 8] + n[k + 8] * w[k + 8] * 0.45
        cv2.fillPoly(img, [pts(np.array([base, tip, back]))], RED, cv2.LINE_AA)

    # the body and its gold belly band
    upper = c + n * (w / 2)[:, None]
    lower = c - n * (w / 2)[:, None]
    cv2.fillPoly(img, [pts(np.concatenate([upper, lower[::-1]]))], GREEN, cv2.LINE_AA)
    belly_in = c - n * (w * 0.1)[:, None]
    cv2.fillPoly(img, [pts(np.concatenate([belly_in, lower[::-1]]))], GOLD, cv2.LINE_AA)
    # belly plates and back scales
    for k in range(4, len(t) - 4, 6):
        cv2.line(img, tuple(pts(belly_in[k]).ravel()), tuple(pts(lower[k]).ravel()), ORANGE, 3)
    for k in range(6, len(t) - 8, 8):
        centre = c[k] + n[k] * w[k] * 0.15
        r = max(int(w[k] * 0.2), 6)
        ang = math.degrees(math.atan2(n[k][1], n[k][0]))
        cv2.ellipse(
            img, tuple(pts(centre).ravel()), (r, r), ang + 180, -70, 70, DARK_GREEN, 3, cv2.LINE_AA
        )
    # a dark rim along the back where the body is wide enough to show it
    rim = c + n * (w / 2 - 16)[:, None]
    wide = w > 52
    cv2.polylines(img, [pts(rim[wide])], False, DARK_GREEN, 4, cv2.LINE_AA)

    # tail fin
    tail = c[-1]
    for a in (-0.9, -0.45, 0.0, 0.45):
        tip = tail + 90 * np.array([math.cos(a), math.sin(a)])
        mid = tail + 45 * np.array([math.cos(a + 0.25), math.sin(a + 0.25)])
        cv2.fillPoly(img, [pts(np.array([tail, mid, tip]))], RED, cv2.LINE_AA)

    # the head, facing left at the neck's start
    hx, hy = c[0]
    skull = np.array(
        [
            [hx + 30, hy - 70],
            [hx - 70, hy - 82],
            [hx - 165, hy - 52],
            [hx - 205, hy - 22],
            [hx - 120, hy - 8],
            [hx + 30, hy - 6],
        ]
    )
    jaw = np.array(
        [
            [hx + 30, hy + 6],
            [hx - 110, hy + 14],
            [hx - 190, hy + 48],
            [hx - 150, hy + 70],
            [hx - 40, hy + 58],
            [hx + 30, hy + 52],
        ]
    )
    # mane: four flames behind the head
    for k in range(4):
        a = -1.5 + k * 0.75
        root = np.array([hx + 15, hy])
        tip = root + 120 * np.array([math.cos(a) * 0.5 + 0.7, math.sin(a)])
        side = root + 50 * np.array([math.cos(a + 0.6), math.sin(a + 0.6)])
        cv2.fillPoly(img, [pts(np.array([root, tip, side]))], ORANGE, cv2.LINE_AA)
    cv2.fillPoly(img, [pts(skull)], GREEN, cv2.LINE_AA)
    cv2.fillPoly(img, [pts(jaw)], GREEN, cv2.LINE_AA)
    # horns
    for dx, length in ((0, 150), (45, 120)):
        horn = np.array(
            [[hx - 40 + dx, hy - 75], [hx + dx, hy - 135], [hx + 40 + dx, hy - 65 - length]]
        )
        cv2.polylines(img, [pts(horn)], False, GOLD, 8, cv2.LINE_AA)
    # eye: a white ring round a red pupil
    cv2.circle(img, (int(hx - 75), int(hy - 42)), 20, WHITE, 4, cv2.LINE_AA)
    cv2.circle(img, (int(hx - 75), int(hy - 42)), 6, RED, -1, cv2.LINE_AA)
    # whiskers, trailing back over the neck
    for sign in (-1, 1):
        s_ = np.linspace(0, 1, 60)
        wx = hx - 160 + 270 * s_
        wy = hy + 75 + sign * 16 + 50 * s_**2 + sign * 18 * np.sin(7 * s_)
        cv2.polylines(img, [pts(np.stack([wx, wy], 1))], False, GOLD, 4, cv2.LINE_AA)
    # fire breath: flame tongues from the open jaw down towards the pearl
    mouth = np.array([hx - 200, hy + 12])
    for k, col in enumerate((RED, ORANGE, GOLD, ORANGE, RED)):
        s_ = np.linspace(0, 1, 50)
        spread = (k - 2) * 40
        fx = mouth[0] - 40 * s_ + spread * s_ + 12 * np.sin(9 * s_ + k)
        fy = mouth[1] + 250 * s_
        cv2.polylines(img, [pts(np.stack([fx, fy], 1))], False, col, 4, cv2.LINE_AA)

    # the flaming pearl the dragon chases
    px, py = int(hx - 170), int(hy + 350)
    for k in range(14):
        a = k * 2 * math.pi / 14
        tip = (int(px + 85 * math.cos(a)), int(py + 85 * math.sin(a)))
        cv2.line(img, (px, py), tip, ORANGE, 4, cv2.LINE_AA)
    cv2.circle(img, (px, py), 38, WHITE, -1, cv2.LINE_AA)
    cv2.circle(img, (px, py), 20, CLOUD, 3, cv2.LINE_AA)
    return img


# ---------------------------------------------------------------- UESTC seal

BLUE = rgb(40, 130, 255)
LIGHT_BLUE = rgb(130, 200, 255)


def _text_on_circle(
    img: np.ndarray,
    text: str,
    centre: tuple[int, int],
    radius: float,
    start_deg: float,
    span_deg: float,
    color: tuple[int, int, int],
    scale: float,
    thickness: int,
    inward: bool = False,
) -> None:
    """Letters along an arc, each upright away from the centre (or towards it)."""
    font = cv2.FONT_HERSHEY_DUPLEX
    n = len(text)
    for k, ch in enumerate(text):
        if ch == " ":
            continue
        frac = (k + 0.5) / n
        ang = math.radians(start_deg + span_deg * frac)
        (tw, th), base = cv2.getTextSize(ch, font, scale, thickness)
        tile = np.zeros((th * 3, th * 3, 3), np.uint8)
        org = (tile.shape[1] // 2 - tw // 2, tile.shape[0] // 2 + th // 2)
        cv2.putText(tile, ch, org, font, scale, color, thickness, cv2.LINE_AA)
        rot = -math.degrees(ang) - 90 if not inward else -math.degrees(ang) + 90
        m = cv2.getRotationMatrix2D((tile.shape[1] / 2, tile.shape[0] / 2), rot, 1.0)
        tile = cv2.warpAffine(tile, m, (tile.shape[1], tile.shape[0]))
        cx = centre[0] + radius * math.cos(ang)
        cy = centre[1] + radius * math.sin(ang)
        x0, y0 = int(cx - tile.shape[1] / 2), int(cy - tile.shape[0] / 2)
        region = img[y0 : y0 + tile.shape[0], x0 : x0 + tile.shape[1]]
        np.maximum(region, tile[: region.shape[0], : region.shape[1]], out=region)


def _arc(cx: float, cy: float, rx: float, ry: float, a0: float, a1: float) -> list:
    """Points of an elliptic arc in the unit letter box (y up), angles in degrees."""
    a = np.radians(np.linspace(a0, a1, 40))
    return list(zip(cx + rx * np.cos(a), cy + ry * np.sin(a), strict=True))


# Single-stroke glyphs in a unit box (x right, y up): a list of polylines each. OpenCV's
# own putText fills its glyphs; a drone letter wants one line of drones per stroke.
GLYPHS: dict[str, list[list[tuple[float, float]]]] = {
    "U": [[(0, 1), (0, 0.32)] + _arc(0.5, 0.32, 0.5, 0.32, 180, 360) + [(1, 1)]],
    "E": [[(1, 1), (0, 1), (0, 0), (1, 0)], [(0, 0.52), (0.78, 0.52)]],
    "S": [
        _arc(0.5, 0.76, 0.46, 0.24, 20, 90)
        + _arc(0.5, 0.76, 0.46, 0.24, 90, 270)
        + _arc(0.5, 0.26, 0.5, 0.26, 90, -90)
        + _arc(0.5, 0.26, 0.5, 0.26, -90, -200)
    ],
    "T": [[(0, 1), (1, 1)], [(0.5, 1), (0.5, 0)]],
    "C": [_arc(0.56, 0.5, 0.56, 0.5, 40, 320)],
    "1": [[(0.2, 0.78), (0.55, 1), (0.55, 0)], [(0.2, 0), (0.9, 0)]],
    "9": [_arc(0.5, 0.68, 0.42, 0.32, 0, 360), _arc(-0.1, 0.68, 1.02, 0.68, 0, -80)],
    "5": [[(0.92, 1), (0.18, 1), (0.12, 0.56)] + _arc(0.48, 0.32, 0.44, 0.32, 135, -160)],
    "6": [_arc(0.5, 0.3, 0.42, 0.3, 0, 360), _arc(1.1, 0.3, 1.02, 0.7, 180, 90)],
}


def draw_text(
    img: np.ndarray,
    text: str,
    x0: float,
    y_base: float,
    height: float,
    width: float,
    gap: float,
    color: tuple[int, int, int],
    thickness: int,
) -> None:
    """Single-stroke capitals and digits, lower-left of the first glyph at (x0, y_base) px."""
    for k, ch in enumerate(text):
        left = x0 + k * (width + gap)
        for stroke in GLYPHS[ch]:
            xy = np.array([[left + u * width, y_base - v * height] for u, v in stroke])
            cv2.polylines(img, [pts(xy)], False, color, thickness, cv2.LINE_AA)


def draw_uestc() -> np.ndarray:
    """A round seal: double ring, a braided band, an atom emblem, UESTC and 1956.

    Drawn for drones: lines at least 3 m apart, letters 18 m tall in single strokes (text
    round the ring at drone spacing would not read, so the band carries a braid instead).
    """
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    c = np.array([SIZE / 2, SIZE / 2])
    for r in (482, 452, 322):
        cv2.circle(img, tuple(pts(c).ravel()), r, BLUE, 5, cv2.LINE_AA)
    # the braid: two waves in antiphase round the band between the rings
    th = np.linspace(0, 2 * math.pi, 1500)
    for phase, color in ((0.0, GOLD), (math.pi, LIGHT_BLUE)):
        r = 387 + 38 * np.sin(20 * th + phase)
        ring = np.stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th)], axis=1)
        cv2.polylines(img, [pts(ring)], True, color, 4, cv2.LINE_AA)
    # the emblem: electron orbits round a nucleus, above the name
    e = (int(c[0]), int(c[1] - 195))
    for a in (0, 60, 120):
        cv2.ellipse(img, e, (122, 40), a, 0, 360, LIGHT_BLUE, 4, cv2.LINE_AA)
    cv2.circle(img, e, 18, RED, -1, cv2.LINE_AA)
    # UESTC, 18 m tall, and 1956 (11 m) under it
    draw_text(img, "UESTC", c[0] - 287, c[1] + 110, 150, 86, 36, GOLD, 6)
    draw_text(img, "1956", c[0] - 158, c[1] + 255, 95, 58, 28, RED, 5)
    return img


# ---------------------------------------------------------------- firework


def _burst(
    img: np.ndarray,
    centre: tuple[int, int],
    rays: int,
    r0: float,
    r1: float,
    colors: list[tuple[int, int, int]],
    phase: float = 0.0,
    droop: float = 0.0,
) -> None:
    """Rays from r0 to r1 px, drooping under gravity, each ending in a spark."""
    cx, cy = centre
    for k in range(rays):
        a = phase + k * 2 * math.pi / rays
        s = np.linspace(r0, r1, 30)
        x = cx + s * math.cos(a)
        y = cy + s * math.sin(a) + droop * ((s - r0) / (r1 - r0)) ** 2
        color = colors[k % len(colors)]
        cv2.polylines(img, [pts(np.stack([x, y], 1))], False, color, 3, cv2.LINE_AA)
        cv2.circle(img, (int(x[-1]), int(y[-1])), 7, color, -1, cv2.LINE_AA)


def draw_firework() -> np.ndarray:
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    gold, red, pink, cyan, green, violet = (
        rgb(255, 200, 40),
        rgb(240, 50, 40),
        rgb(255, 90, 200),
        rgb(60, 220, 255),
        rgb(80, 240, 90),
        rgb(170, 110, 255),
    )
    # the rockets' trails, rising from the ground
    for x0, x1, y1 in ((500, 500, 420), (300, 230, 260), (700, 770, 300)):
        s = np.linspace(0, 1, 50)
        x = x0 + (x1 - x0) * s + 12 * np.sin(10 * s)
        y = 990 - (990 - y1 - 80) * s
        cv2.polylines(img, [pts(np.stack([x, y], 1))], False, rgb(255, 240, 200), 3, cv2.LINE_AA)
    _burst(img, (500, 420), 40, 40, 330, [gold, red], droop=40)
    _burst(img, (500, 420), 16, 70, 170, [cyan], phase=math.pi / 16)
    _burst(img, (230, 260), 20, 25, 185, [pink, violet], droop=25)
    _burst(img, (770, 300), 20, 25, 190, [green, cyan], phase=0.1, droop=25)
    _burst(img, (130, 720), 14, 20, 105, [cyan, gold], droop=12)
    _burst(img, (875, 730), 14, 20, 105, [red, pink], phase=0.2, droop=12)
    cv2.circle(img, (500, 420), 22, rgb(255, 255, 220), -1, cv2.LINE_AA)
    for cx, cy in ((230, 260), (770, 300), (130, 720), (875, 730)):
        cv2.circle(img, (cx, cy), 12, rgb(255, 255, 220), -1, cv2.LINE_AA)
    return img


def main() -> None:
    for name, draw in (("dragon", draw_dragon), ("uestc", draw_uestc), ("firework", draw_firework)):
        out = HERE / f"{name}.png"
        if not cv2.imwrite(str(out), draw()):
            raise SystemExit(f"could not write {out}")
        print(out)


if __name__ == "__main__":
    main()
