"""Point labels that do not overlap: a deterministic greedy placement.

Why: a scatter of configurations has clusters (DMP-MPC, DMP-Warm and their
twins within a few ms of each other), and a label drawn at a fixed offset
lands on its neighbours.  Each label is tried at the candidate positions
around its point, nearest first (right, upper right, lower right, left, ...
at growing distances), and takes the first one that overlaps no label placed
before it, no marker and nothing outside the axes; a label placed away from
its point gets a thin leader line.  No randomness: the same points give the
same picture.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

# (dx, dy) directions, in the order a label is tried: beside the point first
_DIRECTIONS = ((1, 0), (1, 1), (1, -1), (-1, 0), (-1, 1), (-1, -1), (0, 1), (0, -1))
_RADII_PT = (3, 8, 14, 21, 29, 38, 48, 60, 74, 90, 108, 128)
_LEADER_PT = 8  # a label farther from its point than this gets a leader line
OVERLAP_COST = 10  # a box overlap against a leader line crossing a label (1) in a candidate's cost


@dataclass(frozen=True)
class Label:
    x: float  # the point, in data coordinates
    y: float
    text: str
    color: str = "k"
    fontsize: float = 7.0


def _overlaps(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(N,) whether ``box`` (x0, y0, x1, y1) overlaps each of ``boxes``."""
    if not len(boxes):
        return np.zeros(0, dtype=bool)
    return ((box[0] < boxes[:, 2]) & (boxes[:, 0] < box[2]) & (box[1] < boxes[:, 3]) & (boxes[:, 1] < box[3]))


def _crosses(a: np.ndarray, b: np.ndarray, boxes: np.ndarray) -> int:
    """How many of ``boxes`` (N, 4) the segment a-b passes through (Liang-Barsky clipping)."""
    if not len(boxes):
        return 0
    d = b - a
    t0, t1 = np.zeros(len(boxes)), np.ones(len(boxes))
    hit = np.ones(len(boxes), dtype=bool)
    for k in (0, 1):
        for edge, sign in ((boxes[:, k], -1.0), (boxes[:, k + 2], 1.0)):
            p, q = sign * d[k], sign * (edge - a[k])
            if p == 0:
                hit &= q > 0
                continue
            t = q / p
            if p < 0:
                t0 = np.maximum(t0, t)
            else:
                t1 = np.minimum(t1, t)
    return int((hit & (t0 < t1)).sum())


def _leader(anchor: np.ndarray, box: np.ndarray) -> np.ndarray:
    """The end of a label's leader line: the point of its box nearest the anchor."""
    return np.clip(anchor, box[:2], box[2:])


def place(anchors: np.ndarray, sizes: np.ndarray, frame: tuple[float, float, float, float],
          marker: float, obstacles: np.ndarray | None = None, pad: float = 1.0) -> np.ndarray:
    """Lower-left corners (N, 2) of label boxes of ``sizes`` (N, 2: width, height) near
    ``anchors`` (N, 2), all in display points, inside ``frame`` (x0, y0, x1, y1), overlapping
    neither each other, nor the markers (squares of side ``marker`` around every anchor), nor
    ``obstacles`` (M, 4: x0, y0, x1, y1; e.g. error bars), nor the leader lines of the labels
    placed before, and with a leader line that crosses no label.  Greedy, in the given order;
    a label with no free candidate takes its cheapest one: box overlaps first, then leader
    crossings."""
    anchors, sizes = np.asarray(anchors, float), np.asarray(sizes, float)
    h = marker / 2
    markers = np.column_stack([anchors - h, anchors + h])
    if obstacles is not None and len(obstacles):
        markers = np.vstack([markers, np.asarray(obstacles, float)])
    placed = np.zeros((0, 4))
    leaders: list[tuple[np.ndarray, np.ndarray]] = []
    out = np.zeros_like(anchors)
    for i, ((px, py), (w, ht)) in enumerate(zip(anchors, sizes)):
        best, best_cost = None, np.inf
        anchor = anchors[i]
        for r in _RADII_PT:
            for dx, dy in _DIRECTIONS:
                x0 = px + dx * (h + r) - (w if dx < 0 else w / 2 if dx == 0 else 0)
                y0 = py + dy * (h + r) - (ht if dy < 0 else ht / 2 if dy == 0 else 0)
                box = np.array([x0 - pad, y0 - pad, x0 + w + pad, y0 + ht + pad])
                outside = box[0] < frame[0] or box[1] < frame[1] or box[2] > frame[2] or box[3] > frame[3]
                end = _leader(anchor, box)
                # a box on a label or a marker costs more than a leader line across one: a point
                # boxed in by its neighbours' labels gets a crossing leader, never hidden text
                cost = (OVERLAP_COST * (int(_overlaps(box, placed).sum()) + int(_overlaps(box, markers).sum()))
                        + 100 * OVERLAP_COST * outside
                        + _crosses(anchor, end, placed) + sum(_crosses(a, b, box[None]) for a, b in leaders))
                if cost < best_cost:
                    best, best_cost = (x0, y0, box), cost
                if cost == 0:
                    break
            if best_cost == 0:
                break
        out[i] = best[:2]
        placed = np.vstack([placed, best[2]])
        end = _leader(anchor, best[2])
        if np.hypot(*(end - anchor)) > _LEADER_PT:
            leaders.append((anchor, end))
    return out


def draw_labels(ax, labels: Sequence[Label], marker_pt: float = 7.0,
                avoid: Sequence[tuple[float, float, float, float]] = ()) -> list:
    """Annotate ``labels`` on ``ax`` without overlap (``place``), also keeping off the ``avoid``
    boxes (x0, y0, x1, y1 in data coordinates: error bars, say); call once the figure's layout
    and the axes' limits are final (the offsets are in points from each point).  Returns the
    annotations."""
    fig = ax.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_pt = 72.0 / fig.dpi
    sizes = []
    for lb in labels:
        t = ax.text(0, 0, lb.text, fontsize=lb.fontsize)
        bb = t.get_window_extent(renderer)
        t.remove()
        sizes.append((bb.width * to_pt, bb.height * to_pt))
    anchors = ax.transData.transform([(lb.x, lb.y) for lb in labels]) * to_pt
    frame = ax.get_window_extent(renderer)
    boxes = None
    if len(avoid):
        a = np.asarray(avoid, float)
        lo, hi = ax.transData.transform(a[:, :2]) * to_pt, ax.transData.transform(a[:, 2:]) * to_pt
        boxes = np.column_stack([np.minimum(lo, hi), np.maximum(lo, hi)])
    corners = place(anchors, np.array(sizes), tuple(np.array(frame.extents) * to_pt), marker_pt, boxes)
    out = []
    for lb, (ax0, ay0), (cx, cy), (w, ht) in zip(labels, anchors, corners, sizes):
        near = _leader(np.array([ax0, ay0]), np.array([cx, cy, cx + w, cy + ht]))
        far = np.hypot(*(near - (ax0, ay0))) > _LEADER_PT
        out.append(ax.annotate(
            lb.text, (lb.x, lb.y), xytext=(cx - ax0, cy - ay0), textcoords="offset points", ha="left", va="bottom",
            fontsize=lb.fontsize, color=lb.color, zorder=4, annotation_clip=False,
            bbox=dict(boxstyle="square,pad=0", fc="white", ec="none", alpha=0.75),
            arrowprops=dict(arrowstyle="-", lw=0.4, color="0.45", shrinkA=0, shrinkB=2) if far else None))
    return out
