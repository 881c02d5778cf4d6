# A generic full-HD bottom-up DLP printer: the reference machine for benchmarks and examples.
vendor: Generic
model: 1080p DLP (50 µm)
machine_type: Generic 1080p DLP
notes: A typical 1920 x 1080 DLP projector at 50 um pixels. Calibrate pitch and irradiance.
projector:
  resolution_px: [1920, 1080]
  pixel_pitch_um: [50, 50]
  mirror_x: false
  mirror_y: false
  orientation: landscape
  nominal: true
build:
  area_mm: [96, 54]
  max_height_mm: 100
  layer_heights_um: [25, 50, 100]
  nominal: true
light:
  # light source 405 nm: the resin's working curve must be measured at it (not read)
  irradiance_mw_dm2: 350
  nominal: true
exposure:
  layer_s: 30
  burn_in_layers: 3
  burn_in_s: 60
  nominal: true
motion:
  lift_mm: 5
  lift_speed_mm_min: 60
  retract_speed_mm_min: 150
  wait_before_exposure_s: 1
  nominal: true
serial:
  baud: 115200
  nominal: true
