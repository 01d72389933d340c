# Dev family (defaults are chosen here, never on test/): a goal moving up behind a box.
env car2d

region box1 = box((-2, 3), (2, 4))
pred goal = reach((0, 7), 1)

task car_box_up {
    init normal((0, 0), 0.3)
    spec achieve goal ensuring avoid(box1)
    update_pred goal shift (0, 0.5)
}

train 0..5
test 6..
