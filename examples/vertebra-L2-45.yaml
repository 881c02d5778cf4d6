# The paper's closing demonstration (Walker et al. 2017, Fig. 13): a CT-derived lumbar vertebra
# made porous with 200 µm struts and 700 µm pores, printed tilted 45° about x on the EnvisionTEC D4K.
# Mesh: VerSe sub-verse004 L2 (CC BY-SA 2.0, see data/README.md).
name: vertebra-L2-45
printer: envisiontec-d4k
object:
  mesh: {path: data/vertebra-L2-verse004.stl, units: mm, scale: 1.0}
scaffold:
  type: gyroid
  pore_um: 700
  strut_um: 200
  method: exact
  frame: part          # the lattice turns with the part; "machine" keeps it on the printer axes
  # skin_um: 300       # uncomment for a solid 300 µm shell (cortical-bone-like)
orientation: 45          # tilted 45° about x
base: {thickness_mm: 0.5, margin_mm: 1.0}
supports: {enabled: true}   # tips under the lowest points, downward faces and stubs
boundary: prune      # what no tip can reach (stubs over the part itself) is removed
layer_um: 50
output:
  path: out/vertebra-L2-45.zip
  format: zip
