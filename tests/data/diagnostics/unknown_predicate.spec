env arm2link()
pred source[j] = inside(box((12, 2*j), (14, 2*j + 2)))
task t {
    spec achieve sourse[1]
}
