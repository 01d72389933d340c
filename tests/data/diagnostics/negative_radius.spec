env car2d()
pred goal = inside(ball((5, 5), -1))
task t {
    spec achieve goal
}
