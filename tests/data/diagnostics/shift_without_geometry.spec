env car2d()
pred goal = reach((5, 5), 1)
pred t1 = true
task t {
    spec achieve goal ensuring t1
    update_pred t1 shift 1
}
