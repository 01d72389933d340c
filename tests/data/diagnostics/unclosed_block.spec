env car2d()
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
train 0..3
test 4..5
