# Held-out family: reach a goal while staying inside a corridor (inside-safety); the goal
# moves up the corridor, which is long enough for every instance tried.
env car2d

region corridor = box((-1.5, -1.5), (1.5, 200))
pred goal = reach((0, 6), 1)

task car_corridor {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring inside(corridor)
    update_pred goal shift (0, 0.5)
}

train 0..5
test 6..
