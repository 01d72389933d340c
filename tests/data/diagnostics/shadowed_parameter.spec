env car2d()
pred goal = reach((5, 5), 1)
const k = 3
pred g[k] = reach((k, 0), 1)
task t {
    spec achieve goal
}
