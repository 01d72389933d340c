env car2d()
const y = 5 + 0.5 * i
pred goal = reach((4, y), 1)
task t {
    spec achieve goal
}
