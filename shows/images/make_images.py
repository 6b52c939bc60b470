"""Draw the default show's three pictures with OpenCV: dragon, UESTC seal, firework.

Run from anywhere: ``python shows/images/make_images.py`` writes dragon.png, uestc.png and
firework.png beside this script (1000 x 1000 px colour PNGs, bright lines on black).

The pictures are drawn for drones: at the default show's 120 m size a pixel is 0.12 m
and the formation spacing (2.13 m) is about 18 px, so detail finer than that merges into
one line of drones. Each picture carries about 2.5 km of distinct edge line (about 1100
to 1300 points at 2.13 m), so that 900 drones fit with room to spare.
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
    head = np.array(
        [
            [hx + 30, hy - 60],
            [hx - 60, hy - 70],
            [hx - 150, hy - 40],
            [hx - 175, hy - 10],
            [hx - 110, hy - 5],
            [hx - 170, hy + 30],
            [hx - 140, hy + 55],
            [hx - 40, hy + 50],
            [hx + 30, hy + 45],
        ]
    )
    # mane
    for k in range(7):
        a = -1.9 + k * 0.45
        root = np.array([hx + 10, hy])
        tip = root + 110 * np.array([math.cos(a) * 0.6 + 0.6, math.sin(a)])
        side = root + 40 * np.array([math.cos(a + 0.5), math.sin(a + 0.5)])
        cv2.fillPoly(img, [pts(np.array([root, tip, side]))], ORANGE, cv2.LINE_AA)
    cv2.fillPoly(img, [pts(head)], GREEN, cv2.LINE_AA)
    cv2.polylines(img, [pts(head[[3, 4, 5]])], False, (0, 0, 0), 6, cv2.LINE_AA)  # open jaw
    # teeth
    for k in range(4):
        x0 = hx - 160 + k * 28
        cv2.line(img, (int(x0), int(hy - 8)), (int(x0 + 8), int(hy + 12)), WHITE, 3)
    # horns
    for dx, length in ((0, 150), (35, 120)):
        horn = np.array(
            [[hx - 40 + dx, hy - 65], [hx + dx, hy - 130], [hx + 40 + dx, hy - 60 - length]]
        )
        cv2.polylines(img, [pts(horn)], False, GOLD, 10, cv2.LINE_AA)
    # eye and nostril
    cv2.circle(img, (int(hx - 70), int(hy - 38)), 14, WHITE, -1, cv2.LINE_AA)
    cv2.circle(img, (int(hx - 70), int(hy - 38)), 6, (0, 0, 0), -1, cv2.LINE_AA)
    cv2.circle(img, (int(hx - 155), int(hy - 30)), 5, (0, 0, 0), -1, cv2.LINE_AA)
    # whiskers, trailing back over the neck
    for sign in (-1, 1):
        s_ = np.linspace(0, 1, 60)
        wx = hx - 150 + 260 * s_
        wy = hy + 40 + sign * 14 + 60 * s_**2 + sign * 18 * np.sin(7 * s_)
        cv2.polylines(img, [pts(np.stack([wx, wy], 1))], False, GOLD, 4, cv2.LINE_AA)
    # fire breath: flame tongues from the open jaw down towards the pearl
    mouth = np.array([hx - 178, hy + 12])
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


def draw_uestc() -> np.ndarray:
    img = np.zeros((SIZE, SIZE, 3), np.uint8)
    c = (SIZE // 2, SIZE // 2)
    cv2.circle(img, c, 480, BLUE, 5, cv2.LINE_AA)
    cv2.circle(img, c, 455, BLUE, 5, cv2.LINE_AA)
    cv2.circle(img, c, 345, BLUE, 5, cv2.LINE_AA)
    cv2.circle(img, c, 322, LIGHT_BLUE, 3, cv2.LINE_AA)
    _text_on_circle(img, "UNIVERSITY OF ELECTRONIC SCIENCE", c, 400, 180, 180, GOLD, 1.9, 4)
    _text_on_circle(img, "AND TECHNOLOGY OF CHINA", c, 400, 160, -140, GOLD, 1.9, 4, inward=True)
    for a in (170, 10):  # stars between the two lines of text
        x = int(c[0] + 400 * math.cos(math.radians(a)))
        y = int(c[1] + 400 * math.sin(math.radians(a)))
        star = [
            (
                x + 22 * math.cos(math.radians(-90 + 144 * k)),
                y + 22 * math.sin(math.radians(-90 + 144 * k)),
            )
            for k in range(5)
        ]
        cv2.polylines(img, [pts(np.array(star))], True, RED, 4, cv2.LINE_AA)
    # the emblem: electron orbits round a nucleus, above the name
    e = (c[0], c[1] - 140)
    for a in (0, 60, 120):
        cv2.ellipse(img, e, (150, 48), a, 0, 360, LIGHT_BLUE, 4, cv2.LINE_AA)
    cv2.circle(img, e, 22, RED, -1, cv2.LINE_AA)
    # UESTC in bold capitals
    font = cv2.FONT_HERSHEY_TRIPLEX
    (tw, th), _ = cv2.getTextSize("UESTC", font, 4.6, 22)
    cv2.putText(img, "UESTC", (c[0] - tw // 2, c[1] + 110), font, 4.6, GOLD, 22, cv2.LINE_AA)
    (tw, th), _ = cv2.getTextSize("1956", font, 2.2, 8)
    cv2.putText(img, "1956", (c[0] - tw // 2, c[1] + 230), font, 2.2, RED, 8, cv2.LINE_AA)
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
