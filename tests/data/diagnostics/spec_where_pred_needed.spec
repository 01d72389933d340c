env car2d()
pred goal = reach((5, 5), 1)
spec leg = achieve goal
task t {
    spec achieve leg
}
