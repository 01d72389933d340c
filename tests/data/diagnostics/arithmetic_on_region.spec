env car2d()
region r = box((0, 0), (1, 1))
const c = r + 1
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
