"""The five edge operators on a grey image, the ``auto`` rule, and contours (the package
docstring states the thresholds)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..model import EDGE_OPERATORS

GRADIENT_STEP_GREY = 20.0  # Sobel/Prewitt/Roberts: minimum step, grey levels (of 255)
LOG_SIGMA_PX = 1.5
LOG_SWING = 2.5  # LoG zero crossing: minimum 3x3 swing, grey levels / px^2
CANNY_LOW, CANNY_HIGH = 25, 75
AUTO_COVERAGE = 0.97  # auto operator: fraction of the consensus outline to cover
AUTO_TOLERANCE_PX = 2.0


def _gradient_edges(grey: np.ndarray, kx: np.ndarray, ky: np.ndarray, gain: float) -> np.ndarray:
    gx = cv2.filter2D(grey, cv2.CV_32F, kx, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.filter2D(grey, cv2.CV_32F, ky, borderType=cv2.BORDER_REPLICATE)
    return np.hypot(gx, gy) / gain >= GRADIENT_STEP_GREY


def edge_maps(grey: np.ndarray) -> dict[str, np.ndarray]:
    """All five operators on a (H, W) uint8 grey image: operator -> (H, W) bool edge map."""
    g = grey.astype(np.float32)
    sob_x = np.array([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]], np.float32)
    pre_x = np.array([[-1, 0, 1], [-1, 0, 1], [-1, 0, 1]], np.float32)
    rob_a = np.array([[1, 0], [0, -1]], np.float32)
    rob_b = np.array([[0, 1], [-1, 0]], np.float32)
    out = {
        "sobel": _gradient_edges(g, sob_x, sob_x.T.copy(), 4.0),
        # a unit vertical step gives |a| = |b| = 1 on the 2x2 cross, so a norm of sqrt(2)
        "roberts": _gradient_edges(g, rob_a, rob_b, math.sqrt(2.0)),
        "prewitt": _gradient_edges(g, pre_x, pre_x.T.copy(), 3.0),
    }
    blur = cv2.GaussianBlur(g, (0, 0), LOG_SIGMA_PX, borderType=cv2.BORDER_REPLICATE)
    log = cv2.Laplacian(blur, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE)
    kernel = np.ones((3, 3), np.uint8)
    lo = cv2.erode(log, kernel)
    hi = cv2.dilate(log, kernel)
    out["laplacian"] = (log >= 0) & (lo < 0) & (hi - lo >= LOG_SWING)
    out["canny"] = cv2.Canny(grey, CANNY_LOW, CANNY_HIGH, L2gradient=True) > 0
    return {name: out[name] for name in EDGE_OPERATORS}


def choose_operator(maps: dict[str, np.ndarray]) -> tuple[str, str]:
    """The ``auto`` rule (package docstring): returns (operator, the rule in words with numbers)."""
    counts = {k: int(v.sum()) for k, v in maps.items()}
    votes = np.sum([v.astype(np.uint8) for v in maps.values()], axis=0)
    consensus = votes >= 3
    n_cons = int(consensus.sum())
    if n_cons == 0:
        best = max(counts, key=lambda k: counts[k])
        return best, f"auto: no consensus outline; the operator with the most edge pixels ({best})"
    cover: dict[str, float] = {}
    for name, m in maps.items():
        if not m.any():
            cover[name] = 0.0
            continue
        dist = cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_L2, 3)
        cover[name] = float((dist[consensus] <= AUTO_TOLERANCE_PX).mean())
    ok = [k for k in EDGE_OPERATORS if cover[k] >= AUTO_COVERAGE]
    figures = ", ".join(f"{k} {100 * cover[k]:.1f}%/{counts[k]} px" for k in EDGE_OPERATORS)
    if ok:
        best = min(ok, key=lambda k: counts[k])
        rule = (
            f"auto: fewest edge pixels among operators within {AUTO_TOLERANCE_PX:g} px of "
            f">= {100 * AUTO_COVERAGE:g}% of the consensus outline ({n_cons} px marked by >= 3 "
            f"of 5): {figures}"
        )
    else:
        best = max(EDGE_OPERATORS, key=lambda k: cover[k])
        rule = (
            f"auto: no operator covers {100 * AUTO_COVERAGE:g}% of the consensus outline; "
            f"best coverage: {figures}"
        )
    return best, rule


def edge_contours_px(edge: np.ndarray) -> list[np.ndarray]:
    """Ordered pixel paths (x, y) along the edge map's contours, longest first."""
    contours, _ = cv2.findContours(edge.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    paths = [c.reshape(-1, 2).astype(np.float64) + 0.5 for c in contours]
    paths.sort(key=len, reverse=True)
    return paths
