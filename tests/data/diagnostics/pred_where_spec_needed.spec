env car2d()
pred goal = reach((5, 5), 1)
pred g1 = reach((1, 1), 1)
task t {
    spec g1; achieve goal
}
