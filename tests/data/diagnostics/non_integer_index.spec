env car2d()
const h = 2.5
pred goal[j] = reach((j, 0), 1)
task t {
    spec achieve goal[h]
}
