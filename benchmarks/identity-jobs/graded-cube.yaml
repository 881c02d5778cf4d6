name: graded-cube
printer: envisiontec-perfactory-p3-mini-multilens
object: {box: {size_mm: [6, 6, 4]}}
scaffold: {type: gyroid, pore_um: 900, grade: {porosity: [0.6, 0.85], along: x}}
layer_um: 50
exposure: {layer_s: 10}
