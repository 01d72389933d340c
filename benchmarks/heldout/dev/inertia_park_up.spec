# Dev family: the car with inertia parks in a goal moving up per instance.
env inertia_car

pred goal = reach((2, 6), 1)
pred slow = above(2, -1) and below(2, 1) and above(3, -1) and below(3, 1)
pred park = goal and slow

task inertia_park_up {
    init normal((0, 0), 0.3)
    spec achieve park
    update_pred goal shift (0, 0.5)
}

train 0..5
test 6..

learn {
    horizon = 30
}
