# Held-out family: reach a goal round a disc-shaped obstacle, both moving right per instance.
env car2d

region rock = ball((3, 4), 1.5)
pred goal = reach((5, 8), 1)

task car_ball_obstacle {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(rock)
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..
