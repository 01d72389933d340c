# issue 13: an axis whose corners are constant is checked even when the other one is not
env arm2link(l1 = 10, l2 = 10)
pred target[j] = inside(box((7, 2 * j), (6, 2 * j + 2)))
task t {
    spec achieve target[0]
}
