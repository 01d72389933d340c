# Held-out family: a goal behind two staggered boxes (a slalom), the goal moving right.
env car2d

region low = box((-1, 2), (4, 3))
region high = box((2, 5), (7, 6))
pred goal = reach((2, 9), 1)

task car_two_boxes {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring (avoid(low) and avoid(high))
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..
