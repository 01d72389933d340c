env car2d()
pred goal = reach((5, 5), 1, 2)
task t {
    spec achieve goal
}
