# Tower destacking into a horizontal row: the blocks of a vertical tower are laid out
# side by side along the x-axis, on the same side of the arm.
#
# Reproduces: GenRL paper, Fig. 12 ("Pick and Hor. Stack: Same side"), the appendix's
# "Pick and Horizontal Stack - Same Side" and the arm results of Figs. 13-14.
#
# Arm l1 = l2 = 10 (the paper's lengths).  Blocks are w x w with w = 1.5, smaller than
# in tower.spec so that a row of eight fits in the arm's reach.  source[j] = [2.5, 4] x
# [w j, w j + w] is the source tower (h = 8 blocks, gripped from just above: the top one
# at source[h]).  The row lies on the ground, y in [0, w]; it grows towards the tower
# from the far end, so the paper's "leftmost block of the target" moves left by w per
# instance: target[j] = [16.5 - w j, 18 - w j] x [0, w].  Instance i starts at
# source[h - i], puts the block on target[i] and goes back to source[h - 1 - i].
# Abstract graph: 0 -> 1 -> 2.
#
# Paper's numbers: 8 blocks; train on the top four (instances 0..3), test on the other
# four (4..7); GenRL moves all 4 training and all 4 unseen blocks (Figs. 13-14).
#
# Feasibility (elbow-up inverse kinematics, 15 steps per training edge, 60 per test
# episode): every box corner lies 2.5-18.1 from the base (reach 0..20); the legs need
# 1.7-4.8 joint steps of 0.2 rad, at most 9.0 for a whole instance.  Instances 0..7
# are all feasible.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 4 (4, 4, 4, 4, 4); genrl,
# the paper's algorithm at its default settings (run at 09df955), All / 0; genrl with
# kappa_template = io_biases and kappa_noise = 0.2 All / 1 (0, 1, 1, 3, 0).

env arm2link(l1 = 10, l2 = 10)

const h = 8
const w = 1.5

pred source[j] = inside(box((2.5, w * j), (2.5 + w, w * j + w)))
pred target[j] = inside(box((16.5 - w * j, 0), (16.5 - w * j + w, w)))

task tower_horizontal {
    init normal(center(source[h]), 0.3)
    spec achieve target[0]; achieve source[h - 1]
    update_pred source[j] -> source[j - 1]
    update_pred target[j] -> target[j + 1]
    update_init shift (0, -w)
}

train 0..3
test 4..7
