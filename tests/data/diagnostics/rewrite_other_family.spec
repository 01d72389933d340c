env car2d()
pred a[j] = reach((j, 0), 1)
pred b[j] = reach((0, j), 1)
task t {
    spec achieve a[0]
    update_pred a[j] -> b[j]
}
