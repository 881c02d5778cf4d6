name: skin-sphere
printer: envisiontec-perfactory-p3-mini-multilens
object: {sphere: {diameter_mm: 6}}
scaffold: {type: schwarz-p, pore_um: 900, porosity: 0.7, skin_um: 200, skin_faces: [sides]}
position_mm: [20, 15]
layer_um: 50
exposure: {layer_s: 10}
