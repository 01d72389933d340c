# Held-out family: either of two goals (an `or` target), both drifting apart per instance.
env car2d

pred left = reach((-4, 6), 1)
pred right = reach((4, 6), 1)

task car_or_target {
    init normal((0, 0), 0.3)
    spec achieve (left or right)
    update_pred left shift (-0.5, 0.5)
    update_pred right shift (0.5, 0.5)
}

train 0..5
test 6..
