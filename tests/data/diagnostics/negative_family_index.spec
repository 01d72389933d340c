# issue 13: a family index below 0 is found by check, not only by compile
env car2d()
pred g[k] = reach((k, 0), 0.5)
task t {
    spec achieve g[0 - 1]
}
