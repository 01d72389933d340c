env car2d()
pred goal = reach((5, 5), epsilon = 1)
task t {
    spec achieve goal
}
