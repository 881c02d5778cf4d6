name: Standard grey acrylate (commercial-like)
notes: >-
  Typical of commercial 405 nm hobby resins; nominal working curve, calibrate with a windowpane
  or exposure-matrix test.
nominal: true
penetration_depth_um: 150
critical_energy_mj_cm2: 10
density_g_ml: 1.1
overcure_margin: 0.25
print_through_factor: 5
