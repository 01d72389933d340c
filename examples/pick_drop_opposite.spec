# Pick and drop, opposite sides: fetch the top block of a tower and drop it into a
# dropbox on the other side of the arm.
#
# Reproduces: GenRL paper, Fig. 10 ("Pick and Drop: Opposite sides"), the appendix's
# "Pick and Drop - Opposite Side" and the arm results of Figs. 13-14.
#
# Arm l1 = l2 = 5, the paper's lengths for this variant (reach 10).  To fit a tower
# of h = 8 blocks in that reach the blocks are 1 x 1 (w = 1): source[j] = [2, 3] x
# [w j, w j + w], j = 0..7.  The dropbox is [-4, -2] x [0, 2], across the base.  Every
# instance starts at the dropbox; instance i fetches the top block left,
# source[h - 1 - i], and brings it back: achieve source[h - 1]; achieve dropbox in the
# base task, source[j] -> source[j - 1] per instance.  Abstract graph: 0 -> 1 -> 2.
#
# Paper's numbers: 8 blocks; train on the top four (instances 0..3), test on the other
# four (4..7); GenRL moves all 4 training and all 4 unseen blocks (Figs. 13-14).
#
# Feasibility (elbow-up inverse kinematics, 15 steps per training edge, 60 per test
# episode): every box corner lies 2.0-8.5 from the base (reach 0..10); the swing
# across the base takes 5.8-7.7 joint steps of 0.2 rad per leg, at most 15.4 for a
# whole instance.  Instances 0..7 are all feasible.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 4 (3, 4, 4, 4, 4); genrl,
# the paper's algorithm at its default settings (run at 09df955), All / 0; genrl with
# kappa_template = io_biases and kappa_noise = 0.2 All / 1 (1, 2, 0, 1, 0).

env arm2link(l1 = 5, l2 = 5)

const h = 8
const w = 1

pred source[j] = inside(box((2, w * j), (2 + w, w * j + w)))
pred dropbox = inside(box((-4, 0), (-2, 2)))

task pick_drop_opposite {
    init normal(center(dropbox), 0.3)
    spec achieve source[h - 1]; achieve dropbox
    update_pred source[j] -> source[j - 1]
}

train 0..3
test 4..7
