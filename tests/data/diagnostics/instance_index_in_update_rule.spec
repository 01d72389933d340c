env car2d()
pred goal = reach((4, 5), 1)
task t {
    spec achieve goal
    update_pred goal shift (0, 0.5 * i)
}
