env car2d()
const c = (1, 2) + (1, 2, 3)
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
