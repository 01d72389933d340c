env car2d()
pred a = b and reach((1, 1), 1)
pred b = c
pred c = a
task t {
    spec achieve a
}
