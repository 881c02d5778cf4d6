# Walker et al. 2017, section 3.1: PPF (Mn 1500 Da) : DEF 1:1, 3.0 % Irgacure 819,
# 0.4 % Irgacure 784, 0.7 % oxybenzone (by mass).
name: PPF/DEF 1:1, BAPO 3 %, I784 0.4 %, oxybenzone 0.7 %
notes: >-
  The formulation is the paper's; its working curve is not published there. Dp and Ec here are
  nominal, chosen so the paper's 105 mJ/cm2 (30 s at 350 mW/dm2) cures about twice the 50 um layer.
  Measure a working curve (windowpane test) before a clinical print.
nominal: true
penetration_depth_um: 60
critical_energy_mj_cm2: 20
density_g_ml: 1.1
overcure_margin: 0.25
print_through_factor: 5
