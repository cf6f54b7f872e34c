# Held-out test set for the learned detector: a scope (placement, 75° field,
# distortion), an incision point and a seed that no training set uses, at the
# scopes' native 1920×1080, laid out like the paper's Table 3 (three tissue
# backgrounds × three paths, 40 frames each).
#   ./build/lapose generate --config configs/detector-test.yaml --out data/detector-test
#   ./build/lapose eval --data data/detector-test --detector model --out results/detector-test
frames: 360
seed: 9001
sequence_frames: 40
fps: 10.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid", "spiral"]
  schedule: "grid"
workspace:
  incision_mm: [-60.0, -120.0, 190.0]
scopes:
  - {azimuth_deg: 125.0, elevation_deg: 57.0, distance_mm: 98.0, roll_deg: 12.0, hfov_deg: 75.0, distortion: [-0.09, 0.02, 0.0, 0.0, 0.0], circular_field_probability: 0.0}
