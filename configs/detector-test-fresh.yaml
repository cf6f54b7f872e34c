# A second held-out test set, made after the pipeline's thresholds (the pair
# recheck's 10, the withholding's 50) and the edge refiner's variants were
# chosen on the other test sets: a scope placement (between two training
# scopes' azimuths, 30 deg from each), an incision and a seed that no
# training, selection or test set uses, laid out like the paper's Table 3
# (three tissue backgrounds x three paths, 40 frames each). Its figures
# check those choices on a scene they were not picked on
# (models/README.md, "A fresh test set").
#   ./build/lapose generate --config configs/detector-test-fresh.yaml --out data/detector-test-fresh
#   ./build/lapose eval --data data/detector-test-fresh --detector model --out results/detector-test-fresh
frames: 360
seed: 9051
sequence_frames: 40
fps: 10.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid", "spiral"]
  schedule: "grid"
workspace:
  incision_mm: [95.0, 15.0, 190.0]
scopes:
  - {azimuth_deg: -130.0, elevation_deg: 62.0, distance_mm: 104.0, roll_deg: -8.0, hfov_deg: 70.0, distortion: [-0.07, 0.015, 0.0, 0.0, 0.0], circular_field_probability: 0.0}
