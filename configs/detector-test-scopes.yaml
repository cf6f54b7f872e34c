# Three more scopes no set had shown (made 2026-12-25, after every model and
# threshold was chosen): three scope placements (azimuths 20 deg or more from
# any other test set's), an incision point and a seed that no training,
# selection or test set uses; each frame of the motion rendered through all
# three scopes, the three tissue backgrounds x three paths on each, 20 frames
# a sequence. Made first to fit a per-contrast correction of the edge
# refiner's lean on scenes it had not seen (models/README.md, "A lean table
# fitted on held-out scopes": not shipped); its figures say how the unseen
# scope's point 5 and depth bias carry to other unseen scopes.
#   ./build/lapose generate --config configs/detector-test-scopes.yaml --out data/detector-test-scopes
#   ./build/lapose eval --data data/detector-test-scopes --detector model --out results/detector-test-scopes
frames: 540
seed: 9301
sequence_frames: 20
fps: 10.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid", "spiral"]
  schedule: "grid"
workspace:
  incision_mm: [-40.0, 95.0, 190.0]
scopes:
  - {azimuth_deg: -20.0, elevation_deg: 58.0, distance_mm: 102.0, roll_deg: -6.0, hfov_deg: 73.0, distortion: [-0.08, 0.02, 0.0, 0.0, 0.0], circular_field_probability: 0.0}
  - {azimuth_deg: 55.0, elevation_deg: 63.0, distance_mm: 112.0, roll_deg: 9.0, hfov_deg: 68.0, circular_field_probability: 0.0}
  - {azimuth_deg: -155.0, elevation_deg: 55.0, distance_mm: 96.0, roll_deg: 16.0, hfov_deg: 77.0, distortion: [-0.05, 0.01, 0.0, 0.0, 0.0], circular_field_probability: 0.0}
