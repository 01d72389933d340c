# Held-out family: a fixed goal behind a wall that slides right per instance (a moving
# obstacle: the detour changes side as the wall passes the straight line).
env car2d

region wall = box((-3 + 0.5 * i, 4), (1 + 0.5 * i, 5))
pred goal = reach((0, 9), 1)

task car_moving_wall {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(wall)
}

train 0..5
test 6..
