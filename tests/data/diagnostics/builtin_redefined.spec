env car2d()
const pi = 3
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
