#!/usr/bin/python3
"""The edge refiner: a small network that places each shaft side to a
fraction of a pixel from strips cut across it.

Why: the pose's depth is the edge pair's width (1 px of a 60 px shaft is
1.6 % of its distance, ~1.6 mm at 100 mm), and the hand-made refinement
(strongest linear-light step, docs/geometry-pipeline.md) is off by 2-3 px
on the 8-16 % of frames that carry half the depth error: a shadowed side
taken on its shadow's soft border, a dark shaft's rim that fades into a dark
surround. Where the silhouette lies in such a profile depends on the shading
of the rim and the shadow together, which a network trained on exact
silhouettes can learn and a threshold cannot (models/README.md, "Edge
refiner").

Strip geometry (mirrored in src/lapose/edge_detection/edge_refiner.cc): a
strip is STRIP_ALONG x STRIP_ACROSS px of the full-resolution frame, sampled
bilinearly (cv2.remap, border replicated) on a grid whose rows run along
the side (unit t, toward the handle) and whose columns run across it (unit
n, pointing into the shaft):
    frame(i, j) = p + (i - (STRIP_ALONG - 1) / 2) t + (j - (STRIP_ACROSS - 1) / 2) n
so p lies midway between the two centre columns and the shaft is on the
right. The network returns (offset, log_scale): the silhouette lies at
p + offset * n (px), with a Laplace scale exp(log_scale) px.

A paired model (metadata paired = 1; train_edge_refiner.py --paired) also
sees the shaft's opposite side: its input is 2 * STRIP_ACROSS px wide, the
opposite side's strip (cut the same way from that side, at the same place
along the shaft) on the left and the side's own strip on the right
(pair_input), so the shaft lies between the halves' inner ends. Why: where a
side's silhouette is ambiguous (a dark limb against a dark or blurred
surround) the other side shows how this scene lights this shaft, and a
single-strip network's per-scene lean is what biases a scene's depth
(models/README.md, "Not good enough yet").
"""
import cv2
import numpy as np
import torch
import torch.nn as nn

STRIP_ALONG = 16
STRIP_ACROSS = 48


def strip_maps(p, t, n):
    """(map_x, map_y) float32 [STRIP_ALONG, STRIP_ACROSS] for cv2.remap."""
    i = np.arange(STRIP_ALONG, dtype=np.float64) - (STRIP_ALONG - 1) / 2
    j = np.arange(STRIP_ACROSS, dtype=np.float64) - (STRIP_ACROSS - 1) / 2
    ii, jj = np.meshgrid(i, j, indexing="ij")
    mx = p[0] + ii * t[0] + jj * n[0]
    my = p[1] + ii * t[1] + jj * n[1]
    return mx.astype(np.float32), my.astype(np.float32)


def cut_strip(img, p, t, n):
    mx, my = strip_maps(p, t, n)
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def pair_input(own, other):
    """A paired model's input from [N, ALONG, ACROSS, 3] strips: the opposite
    side's on the left, the side's own on the right."""
    return np.concatenate([other, own], axis=2)


def onnx_is_paired(path):
    """Whether an exported edge refiner is paired (its metadata; models
    before the paired form carry no such key)."""
    import onnx
    meta = {p.key: p.value for p in onnx.load(path).metadata_props}
    return meta.get("paired", "0") == "1"


class EdgeNet(nn.Module):
    """About 2.4 M multiply-adds per strip at width 1 (40 K parameters;
    twice that paired), 9.2 M at width 2 (109 K). `across`: the input's
    width (2 * STRIP_ACROSS for a paired model). `width`: every layer's
    channels times this: 2 for the shipped native edge refiner (its
    per-scene lean, which biases a scene's depth, is smaller; 1.8 -> 4.9 ms
    a 1080p frame; models/README.md, "Twice as wide"), 1 for the
    small-frame one."""

    def __init__(self, across=STRIP_ACROSS, width=1):
        super().__init__()
        self.across = across
        c1, c2, c3 = 12 * width, 24 * width, 32 * width

        def conv(cin, cout):
            return nn.Sequential(nn.Conv2d(cin, cout, 3, 1, 1), nn.ReLU(inplace=True))
        self.features = nn.Sequential(
            conv(3, c1), nn.AvgPool2d(2),                     # 8 x 24
            conv(c1, c2), conv(c2, c2), nn.AvgPool2d((2, 1)),  # 4 x 24
            conv(c2, c3), nn.AvgPool2d((4, 1)))               # 1 x 24: across resolution kept for the offset
        self.head = nn.Sequential(nn.Flatten(1), nn.Linear(c3 * (across // 2), 32), nn.ReLU(inplace=True),
                                  nn.Linear(32, 2))

    def forward(self, x):
        # x: BGR in [0, 1], N x 3 x STRIP_ALONG x across.
        return self.head(self.features((x - 0.45) * 4.0))


def limb_points(tip_mm, axis, radius_mm, s_mm):
    """The cylinder's two limbs (where the camera's rays graze it) and its
    axis, at axial distances s_mm from the tip: three arrays [len(s_mm), 3]
    (mm, camera frame; NaN where the camera is inside the cylinder)."""
    a = axis / np.linalg.norm(axis)
    A = tip_mm[None, :] + s_mm[:, None] * a[None, :]
    w = -A
    wp = w - (w @ a)[:, None] * a[None, :]
    h = np.linalg.norm(wp, axis=1)
    ok = h > radius_mm * 1.01
    h = np.where(ok, h, np.nan)
    e1 = wp / h[:, None]
    e2 = np.cross(a[None, :], e1)
    c = (radius_mm ** 2 / h)[:, None]
    q = radius_mm * np.sqrt(np.maximum(0.0, 1 - (radius_mm / h) ** 2))[:, None]
    return A + c * e1 + q * e2, A + c * e1 - q * e2, A


def silhouettes(tip_mm, axis, radius_mm, K, dist, s_mm):
    """The two projected tangent lines of the shaft cylinder (the sides the
    camera sees) and the projected axis, at axial distances s_mm from the
    tip: three arrays [len(s_mm), 2] (image px, lens distortion applied)."""
    out = []
    for P in limb_points(tip_mm, axis, radius_mm, s_mm):
        uv, _ = cv2.projectPoints(P.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
        out.append(uv.reshape(-1, 2))
    return out


def limb_light_angles_deg(limbs, radius_mm, light_mm):
    """The light's angle at each limb of limb_points()' two sides (`limbs`,
    its output): asin of the limb's outward surface normal dotted with the
    unit direction from the limb to the light (deg; + the limb faces the
    light, - it is turned away). Two arrays [len(s_mm)]. Why: a light beside
    the lens lights one limb and leaves the other in its own shade, and the
    edge refiner places the two differently (models/README.md, "Not good
    enough yet")."""
    left, right, A = limbs
    out = []
    for P in (left, right):
        n = (P - A) / radius_mm
        to_light = np.asarray(light_mm, float)[None, :] - P
        cos_to_normal = (n * to_light).sum(axis=1) / np.linalg.norm(to_light, axis=1)
        out.append(np.degrees(np.arcsin(np.clip(cos_to_normal, -1.0, 1.0))))
    return out


def to_tensor(strips):
    """uint8 [N, STRIP_ALONG, across, 3] BGR -> float tensor NCHW in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(strips.transpose(0, 3, 1, 2))).float() / 255.0
