env gym(g = 9.81)
pred goal = above(0, 0.5)
task t {
    spec achieve goal
}
