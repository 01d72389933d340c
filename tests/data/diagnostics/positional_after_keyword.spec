env car2d()
pred goal = reach(target = (5, 5), 1)
task t {
    spec achieve goal
}
