env car2d()
pred goal = reach((1e999, 5), 1)
task t {
    spec achieve goal
}
