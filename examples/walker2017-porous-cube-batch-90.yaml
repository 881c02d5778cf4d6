# Walker et al. 2017, section 3.4: porous PPF cubes (10 mm, 400 µm struts, 1400 µm pores, 88.2 %
# porosity), n = 8 per orientation group on one Perfactory platform; 50 µm layers, 30 s per layer.
# This file: the 90 group. Tilted cubes stand on tapered supports on a 0.5 mm base pad; stubs of
# the cut lattice that would start in mid-air are pruned (docs/build-plate.md).
name: walker2017-porous-cube-batch-90
printer: envisiontec-perfactory-p3-mini-multilens
resin: ppf-def
parts:
  - name: cube-90
    object: {box: {size_mm: [10, 10, 10]}}
    scaffold: {type: gyroid, pore_um: 1400, strut_um: 400, method: exact}
    orientation: 90
    copies: 8
base: {thickness_mm: 0.5, margin_mm: 1.0}
supports: {enabled: false}
boundary: prune
packing: {gap_mm: 2.0}
layer_um: 50
exposure:
  layer_s: 30
  burn_in: {layers: 3, s: 60}
output:
  path: out/walker2017-porous-cube-batch-90.zip
  format: zip
