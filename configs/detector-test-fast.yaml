# The unseen-scope test set (configs/detector-test.yaml: its scope, incision
# and layout) with the tip moving twice as fast: 50 mm/s mean, the quick end
# of what trainees do, so that the scope's 1/60 s exposure smears the shaft
# across its sides by up to ~25 px at 1080p. Measures the pipeline under
# motion blur; another seed than every other set.
#   ./build/lapose generate --config configs/detector-test-fast.yaml --out data/detector-test-fast
#   ./build/lapose eval --data data/detector-test-fast --detector model --out results/fast
frames: 360
seed: 9041
sequence_frames: 40
fps: 10.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid", "spiral"]
  schedule: "grid"
motion:
  speed_mm_s: 50.0
workspace:
  incision_mm: [-60.0, -120.0, 190.0]
scopes:
  - {azimuth_deg: 125.0, elevation_deg: 57.0, distance_mm: 98.0, roll_deg: 12.0, hfov_deg: 75.0, distortion: [-0.09, 0.02, 0.0, 0.0, 0.0], circular_field_probability: 0.0}
