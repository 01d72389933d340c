env car2d(nosie = 0.1)
region obs = box((4, 4), (2, 6))
pred g1 = reach((1, 2))
pred goal = reach((5, 5), 1)
task choice {
    init normal((0, 0), -0.3)
    spec (achieve g1 or achieve g2); achieve goal ensuring avoid(ob)
    update_init shift (0.5, 0, 0)
}
train 0..3
test 2..
learn {
    top_directions = 40
}
