"""Images -> formations: edge maps, an evenly spaced sampler, placement in the show frame.

The stage reads the display images (its only I/O) and returns plain data
(:class:`showgen.model.DisplayFormation`). ``write_formations`` / ``read_formation`` are the
exporter and reader of ``formation_<name>.json``.

Rules stated once, here:

- Edge operators run on the grey image (OpenCV ``COLOR_BGR2GRAY``). Sobel, Prewitt and
  Roberts mark a pixel whose gradient, normalised to the response of a unit step, is at
  least ``GRADIENT_STEP_GREY`` = 20 grey levels (pure blue on black is a step of 29).
  Laplacian of Gaussian (sigma 1.5 px) marks its zero crossings whose 3x3 swing is at least
  ``LOG_SWING`` = 2.5 grey levels/px^2 (a 20-level step swings 3.1, a 10-level one 1.6). Canny:
  ``cv2.Canny(grey, 25, 75, L2gradient=True)`` on OpenCV's unnormalised 3x3 Sobel (a step
  of 19 grey levels reaches 75).
- ``auto`` operator: of the operators whose edges lie within 2 px of at least 97 % of the
  consensus outline (pixels that 3 or more of the 5 operators mark), the one with the
  fewest edge pixels (the thinnest, least doubled lines); if none reaches 97 %, the one
  with the best coverage.
- Sampler: walk each contour of the edge map (longest first) and keep a point when it is
  at least the spacing (Euclidean, metres) from every point kept so far; a rejected
  candidate skips ahead by the arc length it is short by. At the formation spacing this
  gives the display's capacity; for fewer points the spacing is raised until the walk
  yields just enough, and the surplus with the closest neighbours is dropped.
- ``fleet.count: auto``: N = the smallest capacity over the displays that light the whole
  fleet (no ``displays[].points``), capped at launch.rows * launch.cols; when every display
  gives ``points``, N = the largest of them (same cap). The rule, with its numbers, is
  recorded in ``DisplayFormation.fleet_rule``.
- Placement: a vertical display stands in the plane through the origin perpendicular to
  ``site.heading_deg``, facing the audience; image right is the audience's right, image up
  is +z, the image's bottom edge at ``base_altitude_m``, the image centred on the origin
  horizontally; the audience stands h = AB / (2 tan(theta/2)) in front of it. A horizontal
  display lies at altitude h centred over the origin, seen from below by an audience that
  faces ``site.heading_deg``: image up points along the heading (away from the audience),
  image right to the audience's right.
- Spare drones (a display lighting fewer points than the fleet has drones) park lights off
  on a grid at the formation spacing: for a vertical display in a plane two spacings behind
  the picture (away from the audience) from the base altitude up; for a horizontal display
  in rows beyond the picture's far edge, in its plane.

Modules: ``images`` (reading a picture, its size checked first), ``edges`` (the five
operators, the ``auto`` rule, contours), ``sampling`` (the sampler, colours, spread
figures), ``prepare`` (a display read and traced before N is known), ``placement`` (the
display in the show frame, spares, airspace), ``build`` (``build_displays``, the stage),
``document`` (``formation_<name>.json``).
"""

from __future__ import annotations

from .build import build_displays
from .document import FORMATION_FORMAT_VERSION, formation_document, read_formation, write_formations
from .edges import choose_operator, edge_contours_px, edge_maps
from .images import (
    IMAGE_BYTES_PER_PIXEL,
    MAX_IMAGE_PIXELS,
    check_image_size,
    image_size_px,
    read_image_rgb,
)
from .placement import audience_axes, max_extent_m, viewing_distance_m
from .prepare import _where  # the pipeline's config check names a display the same way
from .sampling import linspace_sample, nn_stats, sample_colors, sample_points, walk_sample

__all__ = [
    "FORMATION_FORMAT_VERSION",
    "IMAGE_BYTES_PER_PIXEL",
    "MAX_IMAGE_PIXELS",
    "_where",
    "audience_axes",
    "build_displays",
    "check_image_size",
    "choose_operator",
    "edge_contours_px",
    "edge_maps",
    "formation_document",
    "image_size_px",
    "linspace_sample",
    "max_extent_m",
    "nn_stats",
    "read_formation",
    "read_image_rgb",
    "sample_colors",
    "sample_points",
    "viewing_distance_m",
    "walk_sample",
    "write_formations",
]
