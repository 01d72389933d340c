# Held-out family: the car with inertia passes a waypoint, then parks (slow inside the goal);
# the goal moves up per instance.
env inertia_car

pred via = reach((4, 3), 1)
pred goal = reach((0, 8), 1)
pred slow = above(2, -1) and below(2, 1) and above(3, -1) and below(3, 1)
pred park = goal and slow

task inertia_park_two {
    init normal((0, 0), 0.3)
    spec achieve via; achieve park
    update_pred goal shift (0, 0.5)
}

train 0..5
test 6..

learn {
    horizon = 30
}
