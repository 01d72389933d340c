env car2d()
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
learn {
    seed = 1
    seed = 2
}
