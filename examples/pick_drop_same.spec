# Pick and drop, same side: fetch the top block of a tower and drop it into a dropbox
# on the same side of the arm.
#
# Reproduces: GenRL paper, Fig. 9 ("Pick and Drop: Same side"), the appendix's "Pick
# and Drop - Same Side" and the arm results of Figs. 13-14.
#
# Arm l1 = l2 = 10 (the paper's lengths).  The source tower holds h = 8 blocks of
# w x w, w = 2: source[j] = [8, 10] x [w j, w j + w], j = 0..7.  The dropbox is
# [2, 4] x [0, 2].  Every instance starts at the dropbox; instance i fetches the top
# block left, source[h - 1 - i], and brings it back to the dropbox:
# achieve source[h - 1]; achieve dropbox in the base task, source[j] -> source[j - 1]
# per instance, the start distribution unchanged.  Abstract graph: 0 -> 1 -> 2.
#
# Paper's numbers: 8 blocks; train on the top four (instances 0..3), test on the other
# four (4..7); GenRL moves all 4 training and all 4 unseen blocks (Figs. 13-14).
#
# Feasibility (elbow-up inverse kinematics, 15 steps per training edge, 60 per test
# episode): every box corner lies 2.0-18.9 from the base (reach 0..20); the legs need
# 3.1-9.1 joint steps of 0.2 rad, at most 18.1 for a whole instance.  Instances 0..7
# are all feasible; there are no blocks beyond instance 7.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 4 (4, 4, 4, 4, 4); genrl,
# the paper's algorithm at its default settings (run at 09df955), All / 2; genrl with
# kappa_template = io_biases and kappa_noise = 0.2 All / 1 (1, 2, 0, 1, 1).

env arm2link(l1 = 10, l2 = 10)

const h = 8
const w = 2

pred source[j] = inside(box((8, w * j), (8 + w, w * j + w)))
pred dropbox = inside(box((2, 0), (4, 2)))

task pick_drop_same {
    init normal(center(dropbox), 0.3)
    spec achieve source[h - 1]; achieve dropbox
    update_pred source[j] -> source[j - 1]
}

train 0..3
test 4..7
