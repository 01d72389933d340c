env car2d()
pred goal = reach((5, 5), 1)
pred g2 = reach(centre(box((0, 0), (1, 1))), 1)
task t {
    spec achieve goal; achieve g2
}
