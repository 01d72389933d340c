env car2d()
pred goal = inside(box((6, 4), (4, 6)))
task t {
    spec achieve goal
}
