env car2d()
pred goal = reach((5, 5), 1)
task t {
    init normal((0, 0), 0.3)
    init normal((1, 0), 0.3)
    spec achieve goal
}
