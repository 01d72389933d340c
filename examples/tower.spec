# Tower destacking: pick the top block of the source tower, stack it on the target
# tower on the same side of the arm, go back for the next block.
#
# Reproduces: GenRL paper, Fig. 1 ("Tower Destacking"), the appendix's "Pick and
# Vertical Stack - Same Side" (Fig. 11, "Pick and Vert. Stack: Same Side") and the
# arm results of Figs. 13-14.
#
# Two-link arm, l1 = l2 = 10, base at the origin; the state is the joint angles, each
# step moves each joint by at most 0.2 rad, predicates read the end effector.  Blocks
# are w x w with w = 2.  source[j] is the box [2, 4] x [w j, w j + w] of the source
# tower.  The tower holds h = 8 blocks, in boxes 0..h - 1; the magnet grips a block
# from just above it, so it grips the top block at source[h], the next one at
# source[h - 1], and source[0] is where it ends after the last block.  target[j] is
# the slot of the j-th block stacked on the target tower, [8, 10] x [w j, w j + w].
#
# Instance i (the paper's task_j): start at source[h - i] holding the top block, put it
# on target[i], go back down to source[h - 1 - i] for the next block (instance 7 ends
# at source[0]).  The base task is achieve target[0]; achieve
# source[h - 1] from around source[h]; the update rules lower the source predicates
# (source[j] -> source[j - 1]), raise the target ones (target[j] -> target[j + 1]) and
# move the start one block down (shift (0, -w)).  Abstract graph: 0 -> 1 -> 2.
#
# Paper's numbers: 8 blocks; train on the top four (instances 0..3), test on the other
# four (4..7); GenRL moves all 4 training and all 4 unseen blocks in every variant
# (Figs. 13-14), the only tool to do so.
#
# Feasibility (elbow-up inverse kinematics, 15 steps per training edge, 60 per test
# episode): every box corner lies 2.0-18.9 from the base (reach 0..20); the legs need
# 2.0-9.3 joint steps of 0.2 rad, at most 17.6 for a whole instance.  Instances 0..7
# are all feasible; there are no blocks beyond instance 7.
#
# Measured here (docs/results.md; median of seeds 0-4, train / unseen, the seeds' unseen
# counts in parentheses): genrl-ir, the default method, All / 4 (4, 2, 4, 4, 4; with
# ir_stop = off, 4, 3, 4, 4, 4); genrl, the paper's algorithm at its default settings
# (run at 09df955), All / 0; genrl with kappa_template = io_biases and kappa_noise = 0.2
# All / 0 (0, 0, 0, 0, 0).

env arm2link(l1 = 10, l2 = 10)

const h = 8
const w = 2

pred source[j] = inside(box((2, w * j), (2 + w, w * j + w)))
pred target[j] = inside(box((8, w * j), (8 + w, w * j + w)))

task tower {
    init normal(center(source[h]), 0.3)
    spec achieve target[0]; achieve source[h - 1]
    update_pred source[j] -> source[j - 1]
    update_pred target[j] -> target[j + 1]
    update_init shift (0, -w)
}

train 0..3
test 4..7
