# Walker et al. 2017, section 3.4: the porous cube of walker2017-porous-cube.yaml, tilted 45° about x.
# Standing on an edge, it prints on tapered supports over a 0.5 mm base pad; tips go under the
# lowest points, the downward faces and every strut stub the faces cut (docs/build-plate.md).
name: walker2017-porous-cube-45
printer: envisiontec-perfactory-p3-mini-multilens
resin: ppf-def
object:
  box: {size_mm: [10, 10, 10]}
scaffold:
  type: gyroid
  pore_um: 1400
  strut_um: 400
  method: exact
orientation: 45
base: {thickness_mm: 0.5, margin_mm: 1.0}
supports: {enabled: true}
boundary: prune
layer_um: 50
exposure:
  layer_s: 30
  burn_in: {layers: 3, s: 60}
output:
  path: out/walker2017-porous-cube-45.zip
  format: zip
