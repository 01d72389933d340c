# Held-out family: the two-link arm reaches a target moving along an arc per instance.
env arm2link(l1 = 10, l2 = 10)

pred target = reach((12 * cos(0.5 + 0.1 * i), 12 * sin(0.5 + 0.1 * i)), 1)

task arm_arc {
    spec achieve target
}

train 0..5
test 6..
