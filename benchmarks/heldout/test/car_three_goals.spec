# Held-out family: a sequence of three goals on car2d, the middle one moving up per instance.
env car2d

pred a = reach((4, 0), 1)
pred b = reach((4, 5), 1)
pred c = reach((0, 8), 1)

task car_three_goals {
    init normal((0, 0), 0.3)
    spec achieve a; achieve b; achieve c
    update_pred b shift (0, 0.5)
    update_pred c shift (0, 0.5)
}

train 0..5
test 6..
