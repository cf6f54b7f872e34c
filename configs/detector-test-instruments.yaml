# Held-out instruments: the unseen-scope test set's scope, incision and layout
# (configs/detector-test.yaml) with another seed and every sequence its own
# instrument (appearance.instrument_variety 1), so that it measures how the
# detector copes with heads and finishes other than the configured one.
#   ./build/lapose generate --config configs/detector-test-instruments.yaml --out data/detector-test-instruments
#   ./build/lapose eval --data data/detector-test-instruments --detector model --out results/detector-test-instruments
frames: 360
seed: 9002
sequence_frames: 40
fps: 10.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid", "spiral"]
  schedule: "grid"
  instrument_variety: 1.0
workspace:
  incision_mm: [-60.0, -120.0, 190.0]
scopes:
  - {azimuth_deg: 125.0, elevation_deg: 57.0, distance_mm: 98.0, roll_deg: 12.0, hfov_deg: 75.0, distortion: [-0.09, 0.02, 0.0, 0.0, 0.0], circular_field_probability: 0.0}
