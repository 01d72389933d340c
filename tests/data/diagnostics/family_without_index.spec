env car2d()
pred goal[j] = reach((j, 0), 1)
task t {
    spec achieve goal
}
