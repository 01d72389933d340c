env car2d()
pred goal = inside(box((5, 5)))
task t {
    spec achieve goal
}
