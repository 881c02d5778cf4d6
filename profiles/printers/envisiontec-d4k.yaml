vendor: EnvisionTEC
model: D4K (Desktop 4K)
machine_type: EnvisionTEC D4K
notes: >-
  Build envelope 140 x 83 x 110 mm at 50 um pixels (2800 x 1660 px), as the vendor states for the
  D4K Pro at its 50 um native pixel. Light, exposure and motion are nominal: calibrate.
projector:
  resolution_px: [2800, 1660]
  pixel_pitch_um: [50, 50]
  source: vendor data sheet, D4K Pro (build envelope 140 x 83 x 110 mm, 50 um native XY)
build:
  area_mm: [140, 83]
  max_height_mm: 110
  layer_heights_um: [25, 50, 100]
  source: vendor data sheet, D4K Pro
light:
  # light source 385 nm: the resin's working curve must be measured at it (not read)
  irradiance_mw_dm2: 350
  nominal: true
exposure:
  layer_s: 30
  burn_in_layers: 4
  burn_in_s: 90
  nominal: true
motion:
  lift_mm: 4
  lift_speed_mm_min: 60
  retract_speed_mm_min: 120
  wait_before_exposure_s: 2
  nominal: true
serial:
  baud: 115200
  nominal: true
