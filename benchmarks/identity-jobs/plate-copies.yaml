name: plate-copies
printer: envisiontec-perfactory-p3-mini-multilens
parts:
  - {name: a, object: {box: {size_mm: [4, 4, 3]}}, scaffold: {type: gyroid, pore_um: 900, strut_um: 350}, copies: 3}
  - {name: b, object: {cylinder: {diameter_mm: 4, height_mm: 2}}, orientation: 90}
base: {thickness_mm: 0.2, margin_mm: 0.5, shared: true}
boundary: {mode: skin, skin_mm: 0.2}
layer_um: 50
exposure: {layer_s: 10}
