env car2d()
pred goal[j] = goal[j - 1]
task t {
    spec achieve goal[0]
}
