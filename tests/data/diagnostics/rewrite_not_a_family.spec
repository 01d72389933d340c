env car2d()
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
    update_pred goal[j] -> goal[j + 1]
}
