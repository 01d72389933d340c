env car2d()
pred goal = reach((sqrt(2 - 3), 5), 1)
task t {
    spec achieve goal
}
