env arm2link(l1 = 10, l2 = 10)
const h = 8
pred source[j] = inside(box((12, 2*j), (14, 2*j + 2)))
pred target[j] = inside(box((4, 2*j), (6, 2*j + 2)))
task destack {
    init  normal(center(source[h]), 0.3)
    spec  achieve target[0]; achieve source[h - 1]
    update_pred  source[j] -> source[j - 1]
    update_pred  target[j] -> target[j + 1]
    update_init  shift (0, -2)
}
train 0..3
test 4..7
