env car2d()
pred goal = reach((5, 5), 1)
region obs = box((2, 2), (3, 3))
task t {
    spec achieve goal ensuring obs
}
