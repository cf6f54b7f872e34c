#!/usr/bin/python3
"""The point-1 refiner: a second, small network that looks again at the tip.

Why a second stage: the detector sees the frame at 0.2 scale and gives its
heatmaps at 0.1 scale, so one output cell is 10 px of a 1080p frame; its
sub-cell decoding leaves point 1 about 4 px off (models/README.md). The
refiner sees a 64x64 crop around the detector's point 1 at the resolution of
a frame `reference_width` wide (the width of the frames it was trained on:
960 for the shipped one, two 1080p px per crop px) and gives a map of logits
at the crop's own resolution. It is cheap because the crop is tiny, and it
decouples the tip's precision from the size of the detector's input.

Crop geometry (mirrored in src/lapose/pixel_detection/pixel_detection.cc):
a frame of width W is looked at with k = reference_width / W crop px per
frame px. The crop is the integer square ROI of side n = round(CROP / k) at
(x0, y0) = round(p + 0.5 - n / 2), zero outside the frame, area-resized to
CROP x CROP; crop pixel c <-> frame pixel x0 + (c + 0.5) * n / CROP - 0.5.
The output is one map of logits at crop resolution; the point is its
soft-argmax over the whole crop (integral regression: the expectation of the
pixel coordinates under the softmax of the logits), trained directly with an
L1 loss. Why not the detector's focal heatmap loss: on crops it needed far
more steps to reach a confident peak (measured: after 600 steps most peaks
were still under the 0.3 threshold), while the integral loss trains the
decoded point itself. A refined point farther than MAX_SHIFT crop px from the
detector's is refused (the crop did not hold the tip).
"""
import math

import cv2
import numpy as np
import torch
import torch.nn as nn

import lapose_detector as ld

CROP = 64
MAX_SHIFT = 20.0        # crop px: a farther refined point is refused


class RefineNet(nn.Module):
    """A small U-Net: /1 -> /2 -> /4 (dilated) -> /2 -> /1. About 12 M
    multiply-adds per crop (the detector: ~250 M). No BatchNorm: it made
    training 5x slower here (ld.conv_bn), and residual blocks train without."""

    def __init__(self):
        super().__init__()
        self.s1 = ld.conv_bn(3, 12, 3, 1, norm=False)
        self.s2 = nn.Sequential(ld.conv_bn(12, 24, 3, 2, norm=False), ld.SepConv(24, 24, norm=False))
        self.s4 = nn.Sequential(ld.SepConv(24, 48, 2, norm=False), ld.SepConv(48, 48, d=2, norm=False),
                                ld.SepConv(48, 48, d=2, norm=False))
        self.d2 = ld.SepConv(48 + 24, 24, norm=False)
        self.d1 = ld.SepConv(24 + 12, 12, norm=False)
        self.head = nn.Conv2d(12, 1, 1)
        nn.init.constant_(self.head.bias, -4.0)

    def forward(self, x):
        x = (x - 0.45) * 4.0
        a = self.s1(x)
        b = self.s2(a)
        c = self.s4(b)
        d = self.d2(torch.cat([ld.ShaftNet.up(c), b], 1))
        e = self.d1(torch.cat([ld.ShaftNet.up(d), a], 1))
        return self.head(e)


def crop_roi(u, v, frame_w, reference_width):
    """Integer ROI (x0, y0, n) of the crop around frame point (u, v)."""
    k = reference_width / frame_w
    n = max(8, int(round(CROP / k)))
    return int(math.floor(u + 0.5 - n / 2 + 0.5)), int(math.floor(v + 0.5 - n / 2 + 0.5)), n


def cut_roi(img, x0, y0, n):
    """The n x n ROI at (x0, y0), zero outside the frame."""
    h, w = img.shape[:2]
    roi = np.zeros((n, n, 3), np.uint8)
    xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x0 + n, w), min(y0 + n, h)
    if xb > xa and yb > ya:
        roi[ya - y0:yb - y0, xa - x0:xb - x0] = img[ya:yb, xa:xb]
    return roi


def cut_crop(img, x0, y0, n):
    """cut_roi area-resized to CROP x CROP."""
    roi = cut_roi(img, x0, y0, n)
    if n == CROP:
        return roi
    return cv2.resize(roi, (CROP, CROP), interpolation=cv2.INTER_AREA)


def soft_argmax(logits):
    """logits [B, 1, H, W] (torch) -> [B, 2] expected (x, y) in crop px."""
    b, _, h, w = logits.shape
    p = torch.softmax(logits.reshape(b, -1), 1).reshape(b, h, w)
    xs = torch.arange(w, dtype=logits.dtype)
    ys = torch.arange(h, dtype=logits.dtype)
    return torch.stack([(p.sum(1) * xs).sum(1), (p.sum(2) * ys).sum(1)], 1)


def view(x, i):
    """View i of crops x [B, C, S, S] (mirrored by ApplyRefinerView in
    pixel_detection.cc): transposed for i >= 4, then flipped left-right for
    odd i, then up-down for i in 2, 3, 6, 7."""
    if i >= 4:
        x = x.transpose(2, 3)
    if i & 1:
        x = torch.flip(x, [3])
    if i & 2:
        x = torch.flip(x, [2])
    return x


def undo_view(pt, i):
    """A point (x, y) found in view i of a crop -> the crop's own px."""
    x, y = pt
    if i & 2:
        y = CROP - 1 - y
    if i & 1:
        x = CROP - 1 - x
    if i >= 4:
        x, y = y, x
    return x, y


def refine(model, img, u, v, reference_width, views=1):
    """Frame point (u, v) -> refined (u, v, accepted). With views > 1 the
    refiner looks at the crop's first `views` views (view()) in one batch and
    the points found are averaged (why: models/README.md)."""
    x0, y0, n = crop_roi(u, v, img.shape[1], reference_width)
    crop = cut_crop(img, x0, y0, n)
    x = torch.from_numpy(crop.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    with torch.no_grad():
        found = soft_argmax(model(torch.cat([view(x, i) for i in range(views)], 0))).double().tolist()
    pts = [undo_view(p, i) for i, p in enumerate(found)]
    cx, cy = sum(p[0] for p in pts) / views, sum(p[1] for p in pts) / views
    f = n / CROP
    ru, rv = x0 + (cx + 0.5) * f - 0.5, y0 + (cy + 0.5) * f - 0.5
    if math.hypot(ru - u, rv - v) > MAX_SHIFT * f:
        return u, v, False
    return ru, rv, True
