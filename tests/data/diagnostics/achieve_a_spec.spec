env car2d()
pred g1 = reach((5, 5), 1)
task t {
    spec achieve (achieve g1)
}
