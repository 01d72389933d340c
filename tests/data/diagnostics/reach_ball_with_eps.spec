env car2d()
pred goal = reach(ball((5, 5), 1), eps = 0.5)
task t {
    spec achieve goal
}
