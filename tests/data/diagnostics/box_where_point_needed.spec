env car2d()
pred goal = reach(box((4, 4), (6, 6)), 1)
task t {
    spec achieve goal
}
