env car2d()
pred goal = hold_angle(0, 0.1)
task t {
    spec achieve goal
}
