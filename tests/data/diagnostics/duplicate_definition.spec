env car2d()
pred goal = reach((5, 5), 1)
pred goal = reach((6, 6), 1)
task t {
    spec achieve goal
}
