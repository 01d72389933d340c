# Dev family: the car with inertia visits a waypoint, then a goal behind a wall; the goal
# moves right per instance.
env inertia_car

region wall = box((-1, 5), (5, 6))
pred via = reach((-3, 3), 1)
pred goal = reach((2, 9), 1)

task inertia_wall_seq {
    init normal((0, 0), 0.3)
    spec achieve via; achieve goal ensuring avoid(wall)
    update_pred goal shift (0.5, 0)
}

train 0..5
test 6..
