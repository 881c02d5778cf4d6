name: graded-pore-plate
printer: envisiontec-perfactory-p3-mini-multilens
object: {box: {size_mm: [6, 6, 4]}}
scaffold: {type: gyroid, strut_um: 300, pore_definition: inscribed_sphere, grade: {pore_um: [600, 1000], along: z}}
layer_um: 50
exposure: {layer_s: 10}
