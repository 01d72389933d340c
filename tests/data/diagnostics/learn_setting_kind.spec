env car2d()
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
learn {
    horizon = 12.5
    hidden = (30, box((0, 0), (1, 1)))
}
