# Held-out family: the car with inertia reaches a goal moving diagonally away per instance.
env inertia_car

pred goal = reach((5, 5), 1)

task inertia_diagonal {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (0.4, 0.4)
}

train 0..5
test 6..
