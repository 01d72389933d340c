env car2d()
pred goal = reach((5, 5), 1)
pred g2 = reach((5, hieght), 1)
const height = 2
task t {
    spec achieve goal; achieve g2
}
