env car2d()
const w = 0
pred goal = reach((5 / w, 5), 1)
task t {
    spec achieve goal
}
