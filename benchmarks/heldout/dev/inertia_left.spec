# Dev family: the car with inertia reaches a goal moving left per instance.
env inertia_car

pred goal = reach((-3, 6), 1)

task inertia_left {
    init normal((0, 0), 0.3)
    spec achieve goal
    update_pred goal shift (-0.5, 0)
}

train 0..5
test 6..
