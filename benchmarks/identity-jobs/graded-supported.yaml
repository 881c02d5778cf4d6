name: graded-supported
printer: envisiontec-perfactory-p3-mini-multilens
object: {box: {size_mm: [5, 5, 4]}}
scaffold: {type: gyroid, pore_um: 900, grade: {porosity: [0.6, 0.85], along: x}}
orientation: 45
base: {thickness_mm: 0.3, margin_mm: 1.0}
supports: {enabled: true}
boundary: prune
layer_um: 50
exposure: {layer_s: 10}
