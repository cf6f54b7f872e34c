#!/usr/bin/python3
"""The lapose pixel detector: network, data, augmentation, decoding, export.

One compact fully-convolutional network looks at the letterboxed, downscaled
frame and gives, at half its input resolution,
  * five point heatmaps (logits), one per ordered shaft point (point 1 = tip),
  * two mask logits: shaft and metallic head.
A point is decoded as the arg-max cell refined by a soft-argmax over the 5x5
logits around it (the same decoding is trained by a loss and re-implemented in
C++, src/lapose/pixel_detection). Why heatmaps and not the paper's
box-per-point YOLO: the box centre is regressed from a coarse grid cell, which
cost the paper 1.2-1.7 px (3 px after ONNX); a heatmap with sub-cell decoding
puts the supervision where the point is and shares the decoder with the mask
head that the contour module needs (docs/detector.md gives the numbers).

Used by train_detector.py (training, export) and by eval_detector_torch.py.
Debian's python3-torch 1.13, python3-opencv, python3-numpy, python3-onnx.
"""
import csv
import json
import math
import os

import cv2
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

# Input of the network (BGR, letterboxed at the top-left, zero padding) and
# the stride of its outputs. 384x224: 1920x1080 scales by exactly 0.2 to
# 384x216; 224 (not 216) so that four stride-2 stages divide it evenly.
INPUT_W, INPUT_H = 384, 224
STRIDE = 2
OUT_W, OUT_H = INPUT_W // STRIDE, INPUT_H // STRIDE
NUM_POINTS = 5
HEATMAP_SIGMA_CELLS = 1.25
SOFTARGMAX_RADIUS = 2  # 5x5 window
CLASSES = ["p1", "p2", "p3", "p4", "p5"]
MASK_CHANNELS = ["shaft", "head"]


# --------------------------------------------------------------------------
# Network
# --------------------------------------------------------------------------
def keep_freed_memory():
    """Tell glibc's malloc to keep freed memory instead of handing it back.

    Why: each training step frees and reallocates the same large tensors;
    by default glibc returns them to the kernel (munmap / trim) and takes
    them back page by page, and on this machine those page faults made
    refiner training 3x slower (50 s vs 17 s per 100 steps, two thirds of it
    system time). Same effect as MALLOC_MMAP_THRESHOLD_ / MALLOC_TRIM_THRESHOLD_
    / MALLOC_TOP_PAD_ in the environment. No-op where glibc is absent;
    LAPOSE_KEEP_FREED_MEMORY=0 turns it off (as for the lapose binaries).
    """
    import ctypes
    if os.environ.get("LAPOSE_KEEP_FREED_MEMORY") == "0":
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    m_trim_threshold, m_top_pad, m_mmap_threshold = -1, -2, -3  # malloc.h
    libc.mallopt(m_mmap_threshold, 32 << 20)  # the largest glibc takes on 64-bit
    libc.mallopt(m_trim_threshold, 1 << 30)  # a C int
    libc.mallopt(m_top_pad, 512 << 20)


def conv_bn(cin, cout, k=3, s=1, d=1, groups=1, norm=True):
    """Conv + BatchNorm + ReLU; norm=False: conv with bias + ReLU (PyTorch
    1.13's channels-last BatchNorm backward costs ~5x the convolutions of a
    small net on this CPU, measured on the refiner)."""
    pad = d * (k // 2)
    if not norm:
        return nn.Sequential(nn.Conv2d(cin, cout, k, s, pad, dilation=d, groups=groups, bias=True),
                             nn.ReLU(inplace=True))
    return nn.Sequential(nn.Conv2d(cin, cout, k, s, pad, dilation=d, groups=groups, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class SepConv(nn.Module):
    """Depthwise 3x3 + pointwise 1x1 (MobileNet): ~8x cheaper than a full 3x3,
    which is what keeps inference under a few ms on two CPU cores."""

    def __init__(self, cin, cout, s=1, d=1, norm=True):
        super().__init__()
        self.dw = conv_bn(cin, cin, 3, s, d, groups=cin, norm=norm)
        self.pw = conv_bn(cin, cout, 1, norm=norm)
        self.residual = (s == 1 and cin == cout)

    def forward(self, x):
        y = self.pw(self.dw(x))
        return x + y if self.residual else y


class ShaftNet(nn.Module):
    def __init__(self, width=1.0, norm=True):
        """norm=False: every BatchNorm folded into its convolution's bias, as
        in the exported ONNX file (load_exported_backbone reads one back)."""
        super().__init__()
        c = [int(round(v * width)) for v in (16, 32, 64, 128)]
        self.channels = c
        n = norm
        self.stem = conv_bn(3, c[0], 3, 2, norm=n)                                           # /2
        self.enc1 = nn.Sequential(SepConv(c[0], c[1], 2, norm=n), SepConv(c[1], c[1], norm=n))  # /4
        self.enc2 = nn.Sequential(SepConv(c[1], c[2], 2, norm=n), SepConv(c[2], c[2], norm=n),
                                  SepConv(c[2], c[2], norm=n))  # /8
        # Dilated context at /16: a shaft spans most of the frame, and which
        # end is the tip is a question of the whole instrument.
        self.enc3 = nn.Sequential(SepConv(c[2], c[3], 2, norm=n), SepConv(c[3], c[3], d=2, norm=n),
                                  SepConv(c[3], c[3], d=4, norm=n), SepConv(c[3], c[3], d=2, norm=n))
        self.dec2 = SepConv(c[3] + c[2], c[2], norm=n)
        self.dec1 = SepConv(c[2] + c[1], c[1], norm=n)
        self.dec0 = SepConv(c[1] + c[0], c[0] + 8, norm=n)
        self.head = nn.Sequential(SepConv(c[0] + 8, c[0] + 8, norm=n), nn.Conv2d(c[0] + 8, NUM_POINTS + 2, 1))
        # Start heatmaps near zero probability (focal-loss practice), so early
        # training is not dominated by the background.
        nn.init.constant_(self.head[-1].bias[:NUM_POINTS], -4.0)

    @staticmethod
    def up(x):
        return F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)

    def forward(self, x):
        heat, mask, _ = self.forward_features(x)
        return heat, mask

    def forward_to_d4(self, x):
        """The encoder and the decoder up to /4: (s2, s8, s16, d8, d4)."""
        # x: BGR in [0, 1]. Centre it here so the exported model takes plain
        # scaled pixels.
        x = (x - 0.45) * 4.0
        s2 = self.stem(x)
        s4 = self.enc1(s2)
        s8 = self.enc2(s4)
        s16 = self.enc3(s8)
        d8 = self.dec2(torch.cat([self.up(s16), s8], 1))
        d4 = self.dec1(torch.cat([self.up(d8), s4], 1))
        return s2, s8, s16, d8, d4

    def forward_features(self, x):
        """(heatmaps, mask, features): the two heads and the encoder's and
        decoder's features (s8, s16, d8, d4) that OffsetHead reads."""
        s2, s8, s16, d8, d4 = self.forward_to_d4(x)
        d2 = self.dec0(torch.cat([self.up(d4), s2], 1))
        out = self.head(d2)
        return out[:, :NUM_POINTS].contiguous(), out[:, NUM_POINTS:].contiguous(), dict(s8=s8, s16=s16, d8=d8, d4=d4)


class QuarterHead(nn.Module):
    """Heatmaps and mask at /4 of the input from the backbone's /4 decoder
    features, in place of ShaftNet's /2 stage (dec0 and head, on the largest
    feature maps; without it the network takes 0.72-0.79x the time in
    OpenCV DNN at 320x192, models/README.md): the
    refiner places point 1 to sub-pixel precision from a crop of the frame,
    so the heatmaps only need to find it."""

    def __init__(self, backbone_channels, width=32):
        super().__init__()
        c = backbone_channels
        # The stem's /2 features, pooled, beside d4: the detail of the
        # shaft/head junction that ShaftNet's /2 stage reads from them (a
        # head on d4 alone took a wrong peak for the tip on 1-7 frames in
        # 360, models/README.md).
        self.body = nn.Sequential(SepConv(c[1] + c[0], width, norm=False), SepConv(width, width, norm=False),
                                  SepConv(width, width, norm=False))
        self.out = nn.Conv2d(width, NUM_POINTS + 2, 1)
        nn.init.constant_(self.out.bias[:NUM_POINTS], -4.0)

    def forward(self, d4, s2):
        o = self.out(self.body(torch.cat([d4, F.avg_pool2d(s2, 2)], 1)))
        return o[:, :NUM_POINTS].contiguous(), o[:, NUM_POINTS:].contiguous()


class ShaftNetQuarter(nn.Module):
    """The detector's backbone up to /4 plus QuarterHead; outputs heatmaps
    and mask at /4 (export metadata stride 4)."""

    def __init__(self, net, head):
        super().__init__()
        self.net = net
        self.head = head

    def forward(self, x):
        f = self.net.forward_to_d4(x)
        return self.head(f[-1], f[0])


# Offsets of points 2-5 from point 1, in network-input pixels divided by
# OFFSET_UNIT_PX, at /OFFSET_STRIDE of the input.
OFFSET_UNIT_PX = 64.0
OFFSET_STRIDE = 16


class OffsetHead(nn.Module):
    """Where points 2-5 lie, as offsets from point 1 (CenterNet's regression
    of an object's extent at its centre), read at point 1's position.

    Why not the heatmaps: the shaft looks the same along its length, so a
    heatmap for "10 mm further along" has nothing local to peak on, and the
    detector's own points 2-5 land tens of px short (models/README.md). An
    offset is a metric quantity the image does hold near the tip: the
    shaft's apparent width gives the scale (the spacing is a fixed multiple
    of the diameter in mm) and its taper the foreshortening.

    Inputs, at /8: the backbone's encoder features, its /4 decoder features
    pooled (finer, where the width is), its own mask and heatmaps as
    probabilities (the mask's share of a cell measures the shaft's width).
    Its own stride-2 step and dilated context at /16: the backbone's /16
    context was trained for the heatmaps and, frozen, carried too little of
    the scale (models/README.md gives both heads' figures)."""

    def __init__(self, backbone_channels, width=96):
        super().__init__()
        c = backbone_channels
        cin = c[2] + c[1] + len(MASK_CHANNELS) + NUM_POINTS
        self.body = nn.Sequential(SepConv(cin, width, 2, norm=False), SepConv(width, width, d=2, norm=False),
                                  SepConv(width, width, d=4, norm=False), SepConv(width, width, d=2, norm=False),
                                  SepConv(width, width, norm=False))
        self.out = nn.Conv2d(width, 2 * (NUM_POINTS - 1), 1)
        nn.init.zeros_(self.out.bias)

    def forward(self, heat, mask, feats):
        k = 8 // STRIDE  # /2 maps -> /8
        f = torch.cat([feats["s8"], F.avg_pool2d(feats["d4"], 2), F.avg_pool2d(torch.sigmoid(mask), k),
                       F.max_pool2d(torch.sigmoid(heat), k)], 1)
        return self.out(self.body(f))


class ShaftNetWithOffsets(nn.Module):
    """The detector plus OffsetHead; outputs heatmaps, mask, offsets."""

    def __init__(self, net, head):
        super().__init__()
        self.net = net
        self.offsets = head

    def forward(self, x):
        heat, mask, feats = self.net.forward_features(x)
        return heat, mask, self.offsets(heat, mask, feats)


def load_exported_backbone(onnx_path, width=1.0):
    """A ShaftNet (BatchNorm folded, norm=False) with the weights of an
    exported detector: the ONNX graph's convolutions in execution order are
    the network's nn.Conv2d modules in definition order."""
    import onnx
    from onnx import numpy_helper
    m = onnx.load(onnx_path)
    init = {i.name: numpy_helper.to_array(i) for i in m.graph.initializer}
    convs = [n for n in m.graph.node if n.op_type == "Conv"]
    net = ShaftNet(width, norm=False)
    mods = [mod for mod in net.modules() if isinstance(mod, nn.Conv2d)]
    if len(convs) != len(mods):
        raise SystemExit(f"{onnx_path}: {len(convs)} convolutions, this network has {len(mods)}")
    with torch.no_grad():
        for node, mod in zip(convs, mods):
            w = init[node.input[1]].copy()
            if tuple(w.shape) != tuple(mod.weight.shape):
                raise SystemExit(f"{onnx_path}: convolution {node.name} is {w.shape}, expected "
                                 f"{tuple(mod.weight.shape)}")
            mod.weight.copy_(torch.from_numpy(w))
            mod.bias.copy_(torch.from_numpy(init[node.input[2]].copy()))
    return net


def sample_offsets(off_map, at_px):
    """Bilinear read of an offset map [B, 8, h, w] at network-input pixels
    at_px [B, 2]; returns offsets in input px [B, 4, 2]. Cell centres at
    (i + 0.5) * OFFSET_STRIDE - 0.5, edges clamped (as the C++ decoding)."""
    b, _, h, w = off_map.shape
    gx = ((at_px[:, 0] + 0.5) / OFFSET_STRIDE - 0.5).clamp(0, w - 1)
    gy = ((at_px[:, 1] + 0.5) / OFFSET_STRIDE - 0.5).clamp(0, h - 1)
    # grid_sample with align_corners=True: -1..1 spans the first to last cell centre.
    grid = torch.stack([gx / max(w - 1, 1) * 2 - 1, gy / max(h - 1, 1) * 2 - 1], -1).view(b, 1, 1, 2)
    v = F.grid_sample(off_map, grid.to(off_map.dtype), mode="bilinear", align_corners=True)
    return v.view(b, NUM_POINTS - 1, 2) * OFFSET_UNIT_PX


def decode_offsets(off_map, p1_in, heat_pts):
    """numpy: off_map [8, h, w], p1_in (u, v) and heat_pts (the heatmaps'
    points 2-5, (u, v) or None where absent) in input px -> [(u, v) or None]
    of points 2-5: the offsets' distance along the heatmaps' line only (from
    point 1 along the sum of the heatmap points' displacements), as the C++
    decoding places them (pixel_detection.cc); None where the heatmap point
    is absent."""
    t = torch.from_numpy(np.ascontiguousarray(off_map, np.float32))[None]
    o = sample_offsets(t, torch.tensor([[p1_in[0], p1_in[1]]], dtype=torch.float32))[0].numpy().astype(np.float64)
    d = np.zeros(2)
    for q in heat_pts:
        if q is not None:
            d += np.array(q) - np.array(p1_in)
    n = float(np.linalg.norm(d))
    out = []
    for k, q in enumerate(heat_pts):
        if q is None or n < 1e-9:
            out.append(None if q is None else q)
            continue
        u = d / n
        t_along = float(o[k] @ u)
        out.append((p1_in[0] + u[0] * t_along, p1_in[1] + u[1] * t_along))
    return out


# --------------------------------------------------------------------------
# Geometry of the letterbox (shared with C++: pixel centres at integer
# coordinates, content scaled by s and placed at the top-left).
# --------------------------------------------------------------------------
def letterbox_scale(w, h):
    return min(INPUT_W / w, INPUT_H / h)


def to_input(u, s):
    """Image pixel -> network input pixel."""
    return (u + 0.5) * s - 0.5


def from_input(u, s):
    return (u + 0.5) / s - 0.5


def letterbox(img):
    h, w = img.shape[:2]
    s = letterbox_scale(w, h)
    nw, nh = int(round(w * s)), int(round(h * s))
    out = np.zeros((INPUT_H, INPUT_W, 3), np.uint8)
    if w >= 4 * nw and h >= 4 * nh:  # two area steps, as the C++ path (pixel_detection.cc)
        img = cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    out[:nh, :nw] = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
    return out, s


# --------------------------------------------------------------------------
# Decoding (mirrored in src/lapose/pixel_detection/pixel_detection.cc)
# --------------------------------------------------------------------------
def decode(heat_logits, threshold=0.3, stride=0):
    """heat_logits: [5, OUT_H, OUT_W] numpy (cells of `stride` input px; 0:
    STRIDE). Returns [(u_in, v_in, conf)] in network-input pixels, conf 0
    when absent."""
    stride = stride or STRIDE
    out = []
    r = SOFTARGMAX_RADIUS
    for k in range(heat_logits.shape[0]):
        hm = heat_logits[k]
        idx = int(np.argmax(hm))
        cy, cx = divmod(idx, hm.shape[1])
        conf = 1.0 / (1.0 + math.exp(-float(hm[cy, cx])))
        if conf < threshold:
            out.append((0.0, 0.0, 0.0))
            continue
        y0, y1 = max(cy - r, 0), min(cy + r, hm.shape[0] - 1)
        x0, x1 = max(cx - r, 0), min(cx + r, hm.shape[1] - 1)
        win = hm[y0:y1 + 1, x0:x1 + 1].astype(np.float64)
        e = np.exp(win - win.max())
        e /= e.sum()
        ys, xs = np.mgrid[y0:y1 + 1, x0:x1 + 1]
        gx, gy = float((e * xs).sum()), float((e * ys).sum())
        # Output cell centre -> input pixel.
        out.append(((gx + 0.5) * stride - 0.5, (gy + 0.5) * stride - 0.5, conf))
    return out


# --------------------------------------------------------------------------
# Data: a lapose dataset (ground_truth.csv + images + masks), cached once at
# CACHE_SCALE of its frames so that augmentation never decodes a JPEG.
# --------------------------------------------------------------------------
CACHE_W = 480  # cache width; heights follow the aspect ratio


def read_rows(data_dir):
    with open(os.path.join(data_dir, "manifest.json")) as f:
        manifest = json.load(f)
    if not manifest.get("complete", False):
        raise SystemExit(f"{data_dir}: dataset is incomplete (no complete manifest); regenerate it")
    rows = []
    with open(os.path.join(data_dir, "ground_truth.csv")) as f:
        for r in csv.DictReader(f):
            pts = np.array([[float(r[f"p{k}_u"]), float(r[f"p{k}_v"])] for k in range(1, 6)], np.float32)
            present = np.array([int(r[f"p{k}_present"]) for k in range(1, 6)], np.uint8)
            rows.append(dict(image=os.path.join(data_dir, r["image"]),
                             mask=os.path.join(data_dir, r["mask"]) if r.get("mask") else "",
                             pts=pts, present=present, sequence=int(r["sequence"]), camera=int(r["camera"]),
                             background=r.get("background", ""), path=r.get("path", "")))
    return manifest, rows


def build_cache(data_dir, cache_dir, log=print):
    """Decodes every frame once into uint8 arrays (images, labels) at width
    CACHE_W. Returns dict of numpy arrays (memory-mapped)."""
    manifest, rows = read_rows(data_dir)
    os.makedirs(cache_dir, exist_ok=True)
    done = os.path.join(cache_dir, "done.json")
    first = cv2.imread(rows[0]["image"], cv2.IMREAD_COLOR)
    if first is None:
        raise SystemExit(f"{rows[0]['image']}: cannot read image")
    h0, w0 = first.shape[:2]
    s = CACHE_W / w0
    ch = int(round(h0 * s))
    n = len(rows)
    if not os.path.exists(done):
        imgs = np.lib.format.open_memmap(os.path.join(cache_dir, "images.npy"), "w+", np.uint8, (n, ch, CACHE_W, 3))
        labels = np.lib.format.open_memmap(os.path.join(cache_dir, "labels.npy"), "w+", np.uint8, (n, ch, CACHE_W))
        for i, r in enumerate(rows):
            im = cv2.imread(r["image"], cv2.IMREAD_COLOR)
            if im is None or im.shape[:2] != (h0, w0):
                raise SystemExit(f"{r['image']}: unreadable or of another size than {w0}x{h0}")
            imgs[i] = cv2.resize(im, (CACHE_W, ch), interpolation=cv2.INTER_AREA)
            if r["mask"]:
                m = cv2.imread(r["mask"], cv2.IMREAD_GRAYSCALE)
                labels[i] = cv2.resize(m, (CACHE_W, ch), interpolation=cv2.INTER_NEAREST)
            if i % 500 == 0:
                log(f"cache {data_dir}: {i}/{n}")
        imgs.flush()
        labels.flush()
        pts = np.stack([r["pts"] for r in rows]).astype(np.float32)
        pres = np.stack([r["present"] for r in rows]).astype(np.uint8)
        np.save(os.path.join(cache_dir, "points.npy"), to_input(pts, s) * pres[..., None])
        np.save(os.path.join(cache_dir, "present.npy"), pres)
        meta = dict(scale=s, width=w0, height=h0, n=n, point_spacing_mm=manifest.get("point_spacing_mm", 10.0),
                    sequence=[r["sequence"] for r in rows], camera=[r["camera"] for r in rows],
                    background=[r["background"] for r in rows], path=[r["path"] for r in rows])
        with open(done, "w") as f:
            json.dump(meta, f)
    with open(done) as f:
        meta = json.load(f)
    return dict(images=np.load(os.path.join(cache_dir, "images.npy"), mmap_mode="r"),
                labels=np.load(os.path.join(cache_dir, "labels.npy"), mmap_mode="r"),
                points=np.load(os.path.join(cache_dir, "points.npy")),
                present=np.load(os.path.join(cache_dir, "present.npy")), meta=meta)


# --------------------------------------------------------------------------
# Augmentation (the paper's: 20 % translation, 50 % scale, flips, HSV gains
# 1.5/70/40 %, mosaic with tool-free tiles; ours on top: rotation, blur,
# noise, colour casts, JPEG, circular scope field).
# --------------------------------------------------------------------------
class Augmenter:
    def __init__(self, rng, strong=True):
        self.rng = rng
        self.strong = strong

    def affine(self, cache_w, cache_h, out_w, out_h, base_scale):
        rng = self.rng
        s = base_scale
        ang = 0.0
        tx = ty = 0.0
        fx = fy = 1.0
        if self.strong:
            s *= rng.uniform(0.5, 1.5)
            ang = rng.uniform(-15, 15) if rng.random() < 0.5 else 0.0
            tx, ty = rng.uniform(-0.2, 0.2) * out_w, rng.uniform(-0.2, 0.2) * out_h
            fx = -1.0 if rng.random() < 0.5 else 1.0
            fy = -1.0 if rng.random() < 0.5 else 1.0
        if not self.strong:
            # Plain letterbox, exactly as inference does it.
            return np.array([[s, 0, 0.5 * s - 0.5], [0, s, 0.5 * s - 0.5]], np.float64)
        c, sn = math.cos(math.radians(ang)) * s, math.sin(math.radians(ang)) * s
        a = np.array([[c * fx, -sn * fy], [sn * fx, c * fy]])
        # Centre of the cache frame -> centre of the output + translation.
        src_c = np.array([(cache_w - 1) / 2, (cache_h - 1) / 2])
        dst_c = np.array([(out_w - 1) / 2 + tx, (out_h - 1) / 2 + ty])
        t = dst_c - a @ src_c
        return np.hstack([a, t[:, None]])

    def photometric(self, img):
        rng = self.rng
        # HSV gains as YOLO applies them.
        g = np.array([rng.uniform(-1, 1) * 0.015, rng.uniform(-1, 1) * 0.7, rng.uniform(-1, 1) * 0.4]) + 1
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        hue, sat, val = cv2.split(hsv)
        x = np.arange(256, dtype=np.float32)
        lut_h = ((x * g[0]) % 180).astype(np.uint8)
        lut_s = np.clip(x * g[1], 0, 255).astype(np.uint8)
        lut_v = np.clip(x * g[2], 0, 255).astype(np.uint8)
        img = cv2.cvtColor(cv2.merge((cv2.LUT(hue, lut_h), cv2.LUT(sat, lut_s), cv2.LUT(val, lut_v))),
                           cv2.COLOR_HSV2BGR)
        if rng.random() < 0.5:  # colour cast (white balance of another scope)
            gains = rng.uniform(0.8, 1.2, 3)
            img = np.clip(img.astype(np.float32) * gains, 0, 255).astype(np.uint8)
        if rng.random() < 0.3:
            sigma = rng.uniform(0.3, 1.6)
            img = cv2.GaussianBlur(img, (0, 0), sigma)
        if rng.random() < 0.3:
            noise = rng.normal(0, rng.uniform(1, 8), img.shape).astype(np.float32)
            img = np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8)
        if rng.random() < 0.3:
            q = int(rng.uniform(35, 90))
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return img


def render_sample(cache, i, aug, out_w=INPUT_W, out_h=INPUT_H):
    """One cached frame warped into an out_w x out_h canvas. Returns image,
    labels (at output resolution / STRIDE), points (input px; all five under
    the map, also those `present` drops for leaving the canvas), present."""
    img_c = cache["images"][i]
    lab_c = cache["labels"][i]
    ch, cw = img_c.shape[:2]
    base = min(out_w / cw, out_h / ch)
    m = aug.affine(cw, ch, out_w, out_h, base)
    border = int(aug.rng.integers(0, 60)) if aug.strong else 0
    img = cv2.warpAffine(np.ascontiguousarray(img_c), m, (out_w, out_h), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(border, border, border))
    # Labels straight at the output stride: compose with the /STRIDE map
    # (pixel-centre convention: x_out = (x_in + 0.5)/STRIDE - 0.5).
    ms = m.copy() / STRIDE
    ms[:, 2] += 0.5 / STRIDE - 0.5
    lab = cv2.warpAffine(np.ascontiguousarray(lab_c), ms, (out_w // STRIDE, out_h // STRIDE),
                         flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    pts = cache["points"][i].astype(np.float64)
    pres = cache["present"][i].copy()
    p = pts @ m[:, :2].T + m[:, 2]
    inside = (p[:, 0] >= 0) & (p[:, 0] <= out_w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= out_h - 1)
    pres = pres & inside.astype(np.uint8)
    return img, lab, p.astype(np.float32), pres


def circular_field(img, lab, pts, pres, rng):
    h, w = img.shape[:2]
    r = rng.uniform(0.45, 0.62) * w
    cx, cy = w / 2 + rng.uniform(-0.05, 0.05) * w, h / 2 + rng.uniform(-0.05, 0.05) * h
    yy, xx = np.mgrid[0:h, 0:w]
    outside = (xx - cx) ** 2 + (yy - cy) ** 2 > r * r
    img[outside] = 0
    ly, lx = np.mgrid[0:lab.shape[0], 0:lab.shape[1]]
    lout = ((lx + 0.5) * STRIDE - 0.5 - cx) ** 2 + ((ly + 0.5) * STRIDE - 0.5 - cy) ** 2 > r * r
    lab[lout] = 0
    d2 = (pts[:, 0] - cx) ** 2 + (pts[:, 1] - cy) ** 2
    pres &= (d2 <= r * r).astype(np.uint8)


def make_sample(caches, pick, pick_free, aug, rng, mosaic_p=0.25, circle_p=0.25):
    """pick(): (cache, frame) of any frame; pick_free(): of a tool-free frame
    (or None when there is none). Returns image, labels, points, presence."""
    if aug.strong and pick_free is not None and rng.random() < mosaic_p:
        # Mosaic of four half-size tiles: one frame with its instrument and
        # three tool-free ones (the labels can describe one instrument only).
        img = np.zeros((INPUT_H, INPUT_W, 3), np.uint8)
        lab = np.zeros((OUT_H, OUT_W), np.uint8)
        tw, th = INPUT_W // 2, INPUT_H // 2
        tool_tile = int(rng.integers(0, 4))
        pts = np.zeros((NUM_POINTS, 2), np.float32)
        pres = np.zeros(NUM_POINTS, np.uint8)
        for t in range(4):
            ci, fi = pick() if t == tool_tile else pick_free()
            ti, tl, tp, tpr = render_sample(caches[ci], fi, aug, tw, th)
            ox, oy = (t % 2) * tw, (t // 2) * th
            img[oy:oy + th, ox:ox + tw] = ti
            lab[oy // STRIDE:(oy + th) // STRIDE, ox // STRIDE:(ox + tw) // STRIDE] = tl
            if t == tool_tile:
                pts = tp + np.array([ox, oy], np.float32)
                pres = tpr
    else:
        ci, fi = pick()
        img, lab, pts, pres = render_sample(caches[ci], fi, aug)
    if aug.strong:
        img = aug.photometric(img)
        if rng.random() < circle_p:
            circular_field(img, lab, pts, pres, rng)
    return img, lab, pts, pres


def heatmap_targets(pts, pres, along_sigma_growth_cells=0.0):
    """Gaussian heatmaps [5, OUT_H, OUT_W] at output cells.

    along_sigma_growth_cells > 0: point k's Gaussian (k = 0 for point 1) is
    stretched along the shaft to HEATMAP_SIGMA_CELLS + k * growth, across it
    it stays HEATMAP_SIGMA_CELLS. Why: a point 10-40 mm up a featureless
    shaft can be placed across the shaft but hardly along it; the focal
    loss's negatives, weighted by (1 - target)^4, then punish every cell of
    the shaft near the point, and in most seeds points 2-5 learnt to stay
    under the threshold (train_detector.py --min-val-detection)."""
    ys, xs = np.mgrid[0:OUT_H, 0:OUT_W].astype(np.float32)
    t = np.zeros((NUM_POINTS, OUT_H, OUT_W), np.float32)
    present = [k for k in range(NUM_POINTS) if pres[k]]
    u = None
    if along_sigma_growth_cells > 0 and len(present) >= 2:
        d = pts[present[-1]] - pts[present[0]]
        n = float(np.hypot(d[0], d[1]))
        if n > 1e-6:
            u = d / n
    for k in present:
        gx, gy = (pts[k, 0] + 0.5) / STRIDE - 0.5, (pts[k, 1] + 0.5) / STRIDE - 0.5
        if u is None or k == 0:
            t[k] = np.exp(-((xs - gx) ** 2 + (ys - gy) ** 2) / (2 * HEATMAP_SIGMA_CELLS ** 2))
            continue
        along = (xs - gx) * u[0] + (ys - gy) * u[1]
        across = -(xs - gx) * u[1] + (ys - gy) * u[0]
        s_along = HEATMAP_SIGMA_CELLS + k * along_sigma_growth_cells
        t[k] = np.exp(-along ** 2 / (2 * s_along ** 2) - across ** 2 / (2 * HEATMAP_SIGMA_CELLS ** 2))
    return t


# --------------------------------------------------------------------------
# Losses
# --------------------------------------------------------------------------
def focal_heatmap_loss(logits, target):
    """CenterNet's penalty-reduced focal loss; the positive is the cell
    nearest to the point (target > 0.9 after Gaussian rendering is too
    strict for sub-cell points, so the per-map maximum is used)."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    b, k = target.shape[:2]
    tflat = target.view(b, k, -1)
    tmax, _ = tflat.max(-1, keepdim=True)
    pos = ((tflat >= tmax) & (tmax > 0.3)).float().view_as(target)
    neg = 1 - pos
    pos_loss = -torch.log(p) * (1 - p) ** 2 * pos
    neg_loss = -torch.log(1 - p) * p ** 2 * (1 - target) ** 4 * neg
    npos = pos.sum().clamp(min=1.0)
    return (pos_loss.sum() + neg_loss.sum()) / npos


def softargmax_loss(logits, pts, pres):
    """L1 (in output cells) between the 5x5 soft-argmax around the true cell
    and the true point: trains the sub-cell decoding directly. The windows
    are gathered by index (an unfold of the whole map would copy it 25x)."""
    r = SOFTARGMAX_RADIUS
    b, k, h, w = logits.shape
    gx = (pts[..., 0] + 0.5) / STRIDE - 0.5
    gy = (pts[..., 1] + 0.5) / STRIDE - 0.5
    cx = gx.round().long().clamp(r, w - 1 - r).view(-1, 1)
    cy = gy.round().long().clamp(r, h - 1 - r).view(-1, 1)
    off = torch.arange(-r, r + 1)
    oy, ox = torch.meshgrid(off, off, indexing="ij")
    ox, oy = ox.reshape(1, -1), oy.reshape(1, -1)
    idx = (cy + oy) * w + (cx + ox)  # [b*k, 25]
    win = torch.gather(logits.reshape(b * k, h * w), 1, idx)
    prob = torch.softmax(win, 1)
    ex = (prob * ox.to(logits.dtype)).sum(1) + cx.view(-1).to(logits.dtype)
    ey = (prob * oy.to(logits.dtype)).sum(1) + cy.view(-1).to(logits.dtype)
    m = pres.view(-1).to(logits.dtype)
    err = (ex - gx.view(-1)).abs() + (ey - gy.view(-1)).abs()
    return (err * m).sum() / m.sum().clamp(min=1.0)


def mask_loss(logits, labels):
    shaft = (labels == 1).float()
    head = (labels == 2).float()
    target = torch.stack([shaft, head], 1)
    bce = F.binary_cross_entropy_with_logits(logits, target)
    p = torch.sigmoid(logits[:, 0])
    inter = (p * shaft).sum((1, 2))
    dice = 1 - (2 * inter + 1) / (p.sum((1, 2)) + shaft.sum((1, 2)) + 1)
    return bce + 0.5 * dice.mean()
