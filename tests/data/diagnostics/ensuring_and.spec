env car2d()
region a = box((1, 1), (2, 2))
region b = box((3, 3), (4, 4))
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal ensuring avoid(a) and avoid(b)
}
