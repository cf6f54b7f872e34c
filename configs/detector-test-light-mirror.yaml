# The unseen-scope test set (configs/detector-test.yaml, seed 9001) with the scope's
# light mirrored through the lens, (-5, 4, 0) mm instead of the renderer's default (5, -4, 0) mm
# that every training set uses: how much the learned edge refiner depends on where
# the light sits (models/README.md, "Not good enough yet").
#   ./build/lapose generate --config configs/detector-test-light-mirror.yaml --out data/detector-test-light-mirror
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
render:
  light_offset_mm: [-5.0, 4.0, 0.0]
