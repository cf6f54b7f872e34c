# The standard geometry benchmark: the reference paper's test layout (Sec.
# III-D1) — three tissue backgrounds × three paths, one scope, 1920×1080 —
# as nine sequences of 100 frames (900 frames, 30 fps).
# Regenerate with:
#   ./build/lapose generate --config configs/benchmark.yaml --out data/benchmark
# and evaluate with:
#   ./build/lapose eval --data data/benchmark --out results/benchmark
frames: 900
seed: 2025
sequence_frames: 100
fps: 30.0
image_width: 1920
image_height: 1080
scopes:
  - azimuth_deg: -75.0
    elevation_deg: 58.0
    distance_mm: 105.0
    roll_deg: 0.0
    hfov_deg: 70.0
    distortion: [-0.12, 0.03, 0.0, 0.0, 0.0]
    circular_field_probability: 0.0
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid", "spiral"]
  schedule: "grid"
