# Held-out family: the car with inertia reaches a goal round a disc, the goal moving up.
env inertia_car

region rock = ball((0, 4), 1.5)
pred goal = reach((0, 8), 1)

task inertia_ball_obstacle {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(rock)
    update_pred goal shift (0, 0.5)
}

train 0..5
test 6..
