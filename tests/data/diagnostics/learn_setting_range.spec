env car2d()
pred goal = reach((5, 5), 1)
task t {
    spec achieve goal
}
learn {
    threshold = 1.5
    guard_features = indx
}
