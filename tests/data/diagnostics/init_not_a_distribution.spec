env car2d()
pred goal = reach((5, 5), 1)
task t {
    init box((0, 0), (1, 1))
    spec achieve goal
}
